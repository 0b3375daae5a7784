"""Balance-corrected PD targets that hold the G1 standing still (layer: robot).

Why this exists: with BeyondMimic's gains (Kp = armature * (2 pi 10 Hz)^2) a G1 holding its
default pose under joint PD alone is an inverted pendulum that cannot stand. Both ankles
together give about 57 N m/rad against a gravity stiffness m g h of about 215 N m/rad, and
the waist pitch joint (28.5 N m/rad) holds a torso whose m g h is about 30 N m/rad; the robot
falls in about 1.2 s. A tracking policy supplies this balance; for tests, e-stop and
standing without a policy we add the two classic corrections on top of the PD targets:
- ankle strategy: ankle pitch/roll targets move with the centre of mass offset over the feet;
- torso strategy: waist pitch/roll targets counter the torso's tilt from upright.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from switch_app.robot.g1 import RobotCfg, body_ids, robot_cfg


@dataclass(frozen=True)
class StandCfg:
    """Gains of the balance correction (targets in rad per metre or per rad)."""

    com_gain: float = 10.0
    """Ankle target change per metre of COM offset from the feet centre, rad/m."""
    com_vel_gain: float = 2.0
    """Ankle target change per m/s of root velocity, rad s/m."""
    torso_gain: float = 1.0
    """Waist target change per rad of torso tilt, rad/rad."""
    torso_rate_gain: float = 0.05
    """Waist target change per rad/s of torso tilt rate, rad s/rad."""
    foot_centre_offset: float = 0.035
    """Foot centre ahead of the ankle roll link, m."""


class StandController:
    """Compute PD targets that hold a joint pose while balancing the G1 upright."""

    def __init__(
        self, model: mujoco.MjModel, cfg: StandCfg = StandCfg(), robot: RobotCfg | None = None
    ):
        self.cfg, robot = cfg, robot or robot_cfg()
        names = list(robot.joint_names)
        self._ankle_pitch = [names.index(f"{s}_ankle_pitch_joint") for s in ("left", "right")]
        self._ankle_roll = [names.index(f"{s}_ankle_roll_joint") for s in ("left", "right")]
        self._waist_pitch = names.index("waist_pitch_joint")
        self._waist_roll = names.index("waist_roll_joint")
        self._feet = body_ids(model, robot.feet)
        self._torso = int(body_ids(model, ["torso_link"])[0])
        self._root = int(body_ids(model, [robot.root_body])[0])

    def targets(self, data: mujoco.MjData, joint_pos: np.ndarray) -> np.ndarray:
        """Return (29,) PD targets: ``joint_pos`` plus the balance corrections."""
        c = self.cfg
        feet = data.xpos[self._feet]  # (2, 3)
        heading = data.xmat[self._root].reshape(3, 3)[:, 0]
        centre = feet.mean(axis=0) + c.foot_centre_offset * heading
        e = data.subtree_com[self._root, :2] - centre[:2]
        v = data.qvel[:2]
        out = joint_pos.copy()
        out[self._ankle_pitch] += c.com_gain * e[0] + c.com_vel_gain * v[0]
        out[self._ankle_roll] -= c.com_gain * e[1] + c.com_vel_gain * v[1]
        # Torso tilt: the torso z axis in world; x component = forward lean, y = side lean.
        z = data.xmat[self._torso].reshape(3, 3)[:, 2]
        w = data.cvel[self._torso, :3]  # angular velocity (world-aligned, at COM frame)
        out[self._waist_pitch] -= (
            c.torso_gain * np.arcsin(np.clip(z[0], -1, 1)) + c.torso_rate_gain * w[1]
        )
        out[self._waist_roll] += (
            c.torso_gain * np.arcsin(np.clip(z[1], -1, 1)) - c.torso_rate_gain * w[0]
        )
        return out
