<!-- Switch scene for the G1: floor, light, sky and solver options. The robot is attached in
     code (switch_app.robot.g1.build_spec) from the MJCF that the mjlab package ships. -->
<mujoco model="switch_g1_scene">
  <option timestep="0.005" iterations="10" ls_iterations="20" cone="pyramidal" integrator="implicitfast"/>
  <statistic center="0 0 0.7" extent="1.6"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="135" elevation="-20" offwidth="1280" offheight="720"/>
    <quality shadowsize="4096"/>
  </visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
      rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
      reflectance="0.1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 3.5" dir="0 0 -1" directional="true" castshadow="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="groundplane" contype="1"
      conaffinity="1" condim="3" friction="1.0 0.005 0.0001"/>
  </worldbody>
</mujoco>
