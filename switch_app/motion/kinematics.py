"""Forward kinematics, resampling and finite-difference velocities for clips (layer: motion).

All quaternions are wxyz. FK is MuJoCo's own (``mj_kinematics``) on the G1 model.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from switch_app.motion.clip import MotionClip
from switch_app.robot import g1

POLICY_FPS = 50.0


@dataclass(frozen=True)
class ContactLabelCfg:
    """Self-labelled foot contacts (KungfuBot): low and slow foot means contact."""

    height: float = 0.12
    """Foot body (ankle roll link) height below which a foot may be in contact, m."""
    speed: float = 0.6
    """Foot speed below which a foot may be in contact, m/s (per-frame displacement * fps)."""


def gravity_b(root_quat_w: np.ndarray) -> np.ndarray:
    """Return the unit gravity direction (N, 3) in the root frame of wxyz quaternions (N, 4).

    The world's -z seen in the body: minus the third row of the rotation matrix.
    """
    w, x, y, z = (root_quat_w[..., i] for i in range(4))
    return -np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def tilt_gap(g_a: np.ndarray, g_b: np.ndarray) -> np.ndarray:
    """Return |g_a - g_b| (...,) of unit gravity directions seen in two body frames (0 to 2).

    Yaw-free: 1.0 is 60 deg of tilt between the two bodies, 2.0 upside down. It gates the
    skill graph's hops (``GraphCfg.max_tilt_gap``), the anchor-tilt termination
    (``TerminationCfg.anchor_tilt_threshold``), the training's fallen-state resets
    (``LyingStartCfg.fallen_max_tilt_gap``) and the scheduler's recovery entries
    (``SchedulerCfg.max_entry_tilt_gap``).
    """
    return np.linalg.norm(g_a - g_b, axis=-1)


def long_axis_yaw(root_quat_w: np.ndarray) -> float:
    """Yaw of a lying body's long axis (the root's z axis projected on the floor), rad.

    A lying root's heading (the yaw of its x axis) is ill-conditioned: face down or on the
    back that axis points nearly straight down or up, and a few degrees of pitch turn its
    floor projection around (roll_over's face-down frames head -162 deg, get_up's 0).
    """
    w, x, y, z = (float(v) for v in root_quat_w)
    return float(np.arctan2(2 * (y * z - w * x), 2 * (x * z + w * y)))  # x, y of R @ (0, 0, 1)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """Reorder quaternions (..., 4) from wxyz to xyzw (scipy's order)."""
    return q[..., [1, 2, 3, 0]]


def xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """Reorder quaternions (..., 4) from xyzw to wxyz."""
    return q[..., [3, 0, 1, 2]]


def continuous_quats(q: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive quaternions (T, 4) lie in the same hemisphere."""
    q = q.copy()
    for t in range(1, len(q)):
        if np.dot(q[t], q[t - 1]) < 0:
            q[t] = -q[t]
    return q


def resample(
    times_src: np.ndarray,
    root_pos: np.ndarray,
    root_quat_wxyz: np.ndarray,
    joint_pos: np.ndarray,
    fps_out: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Resample a motion to ``fps_out``: linear for positions, slerp for the root rotation.

    Returns (root_pos (T', 3), root_quat wxyz (T', 4), joint_pos (T', 29)).
    """
    duration = times_src[-1] - times_src[0]
    n = int(np.floor(duration * fps_out + 1e-9)) + 1
    t_out = times_src[0] + np.arange(n) / fps_out
    pos = np.stack([np.interp(t_out, times_src, root_pos[:, i]) for i in range(3)], axis=1)
    jp = np.stack(
        [np.interp(t_out, times_src, joint_pos[:, i]) for i in range(joint_pos.shape[1])], axis=1
    )
    rot = Slerp(times_src, Rotation.from_quat(wxyz_to_xyzw(root_quat_wxyz)))(t_out)
    quat = continuous_quats(xyzw_to_wxyz(rot.as_quat()))
    return pos, quat, jp


def angular_velocity_w(quat_wxyz: np.ndarray, fps: float) -> np.ndarray:
    """World-frame angular velocity (T, ..., 3) from orientations (T, ..., 4) by central diffs.

    omega_w = log(q_{t+1} q_{t-1}^{-1}) / (2 dt), one-sided at the ends.
    """
    shape = quat_wxyz.shape
    q = quat_wxyz.reshape(shape[0], -1, 4)
    r = [Rotation.from_quat(wxyz_to_xyzw(q[:, b])) for b in range(q.shape[1])]
    out = np.zeros((shape[0], q.shape[1], 3))
    t = shape[0]
    if t < 2:
        return out.reshape(*shape[:-1], 3)
    for b, rb in enumerate(r):
        fwd = (rb[1:] * rb[:-1].inv()).as_rotvec() * fps  # (T-1, 3) between frames
        w = np.zeros((t, 3))
        w[0], w[-1] = fwd[0], fwd[-1]
        w[1:-1] = 0.5 * (fwd[1:] + fwd[:-1])
        out[:, b] = w
    return out.reshape(*shape[:-1], 3)


def linear_velocity(x: np.ndarray, fps: float) -> np.ndarray:
    """Finite-difference velocity along axis 0 (central inside, one-sided at ends)."""
    if x.shape[0] < 2:
        return np.zeros_like(x)
    return np.gradient(x, 1.0 / fps, axis=0)


def forward_kinematics(model: mujoco.MjModel, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run MuJoCo FK on (T, 36) qpos; return body pos (T, B, 3) and quat wxyz (T, B, 4).

    B = model.nbody - 1 (the world body is dropped).
    """
    data = mujoco.MjData(model)
    t = qpos.shape[0]
    pos = np.zeros((t, model.nbody - 1, 3))
    quat = np.zeros((t, model.nbody - 1, 4))
    for i in range(t):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(model, data)
        pos[i] = data.xpos[1:]
        quat[i] = data.xquat[1:]
    return pos, quat


def label_contacts(
    body_pos_w: np.ndarray, foot_idx: np.ndarray, fps: float, cfg: ContactLabelCfg
) -> np.ndarray:
    """Return (T, 2) bool: foot low (z < height) and slow (speed < cfg.speed)."""
    feet = body_pos_w[:, foot_idx]  # (T, 2, 3)
    speed = np.linalg.norm(linear_velocity(feet, fps), axis=-1)
    return (feet[..., 2] < cfg.height) & (speed < cfg.speed)


def clip_from_qpos(
    name: str,
    fps: float,
    root_pos: np.ndarray,
    root_quat_wxyz: np.ndarray,
    joint_pos: np.ndarray,
    model: mujoco.MjModel | None = None,
    contact_cfg: ContactLabelCfg = ContactLabelCfg(),
    tags: tuple[str, ...] = (),
) -> MotionClip:
    """Build a full MotionClip from root + joint trajectories: FK, velocities, contacts."""
    model = model or g1.load_model(copy=False)
    root_quat_wxyz = continuous_quats(
        root_quat_wxyz / np.linalg.norm(root_quat_wxyz, axis=1, keepdims=True)
    )
    qpos = np.concatenate([root_pos, root_quat_wxyz, joint_pos], axis=1)
    body_pos, body_quat = forward_kinematics(model, qpos)
    names = g1.robot_body_names(model)
    feet = np.array([names.index(f) for f in g1.robot_cfg().feet])
    clip = MotionClip(
        name=name,
        fps=float(fps),
        root_pos_w=root_pos.astype(np.float64),
        root_quat_w=root_quat_wxyz.astype(np.float64),
        joint_pos=joint_pos.astype(np.float64),
        joint_vel=linear_velocity(joint_pos, fps),
        body_pos_w=body_pos,
        body_quat_w=body_quat,
        body_lin_vel_w=linear_velocity(body_pos, fps),
        body_ang_vel_w=angular_velocity_w(body_quat, fps),
        contact=label_contacts(body_pos, feet, fps, contact_cfg),
        body_names=names,
        tags=tuple(tags),
    )
    clip.validate(name)
    return clip
