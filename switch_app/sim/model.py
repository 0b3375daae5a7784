"""Tracking-env model: the G1 scene plus the sensors the env reads (layer: sim).

Everything the rewards need per step comes back from ``mujoco.rollout`` as sensor data, so
no per-env Python FK runs in the loop: keypoint frame pose and velocity (tracked bodies and
the head site), a touch sensor under each sole, actuator forces, and the centre of mass
and its velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from switch_app.robot import g1
from switch_app.robot.g1 import RobotCfg

# Sole touch sites: a box under each ankle roll link covering the 7 foot capsules.
_SOLE_POS = (0.04, 0.0, -0.035)
_SOLE_HALF = (0.105, 0.045, 0.025)


@dataclass(frozen=True)
class SensorLayout:
    """Slices into the sensordata vector; K keypoints."""

    pos: slice
    quat: slice
    lin_vel: slice
    ang_vel: slice
    touch: slice
    force: slice
    com_pos: slice
    com_vel: slice
    num_keypoints: int


def build_env_model(
    robot: RobotCfg | None = None, timestep: float = 0.005
) -> tuple[mujoco.MjModel, SensorLayout]:
    """Compile the G1 scene with keypoint, sole-touch and actuator-force sensors."""
    robot = robot or g1.robot_cfg()
    spec = g1.build_spec(robot)
    spec.option.timestep = timestep
    head = robot.head_site["name"]
    keypoints = [(b, mujoco.mjtObj.mjOBJ_XBODY) for b in robot.tracked_bodies]
    keypoints.append((head, mujoco.mjtObj.mjOBJ_SITE))
    kinds = (
        mujoco.mjtSensor.mjSENS_FRAMEPOS,
        mujoco.mjtSensor.mjSENS_FRAMEQUAT,
        mujoco.mjtSensor.mjSENS_FRAMELINVEL,
        mujoco.mjtSensor.mjSENS_FRAMEANGVEL,
    )
    for kind in kinds:
        for name, obj in keypoints:
            # XBODY = the body frame (xpos/xquat, what our clip FK stores); BODY = inertial.
            spec.add_sensor(type=kind, objtype=obj, objname=name)
    for foot in robot.feet:
        site = spec.body(foot).add_site(
            name=f"{foot}_sole",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=_SOLE_POS,
            size=_SOLE_HALF,
            group=5,
        )
        spec.add_sensor(
            type=mujoco.mjtSensor.mjSENS_TOUCH, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site.name
        )
    for j in robot.joint_names:
        spec.add_sensor(
            type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
            objtype=mujoco.mjtObj.mjOBJ_ACTUATOR,
            objname=j,
        )
    for kind in (mujoco.mjtSensor.mjSENS_SUBTREECOM, mujoco.mjtSensor.mjSENS_SUBTREELINVEL):
        spec.add_sensor(type=kind, objtype=mujoco.mjtObj.mjOBJ_BODY, objname=robot.root_body)
    model = spec.compile()
    k = len(keypoints)
    sizes = [3 * k, 4 * k, 3 * k, 3 * k, len(robot.feet), len(robot.joint_names), 3, 3]
    # Our sensors come after any the asset MJCF declares (mjlab's G1 has IMU sensors).
    o = model.nsensordata - sum(sizes) + np.cumsum([0, *sizes])
    layout = SensorLayout(*(slice(int(o[i]), int(o[i + 1])) for i in range(8)), num_keypoints=k)
    return model, layout
