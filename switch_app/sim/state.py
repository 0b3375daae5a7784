"""Measured robot state and heading-frame transforms for obs, rewards, metrics (layer: sim)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from switch_app.motion.kinematics import gravity_b, tilt_gap
from switch_app.reference.frame import quat_conj, quat_mul, quat_rotate, yaw_of, yaw_quat

__all__ = ["gravity_b", "tilt_gap"]  # re-exported: the obs, env and scheduler import them here


@dataclass(frozen=True, eq=False)
class RobotState:
    """What the env measured after a policy step; N envs, K keypoints."""

    qpos: np.ndarray
    """(N, 36)."""
    qvel: np.ndarray
    """(N, 35); qvel[:, 3:6] is the root angular velocity in the root (body) frame."""
    body_pos_w: np.ndarray
    """(N, K, 3)."""
    body_quat_w: np.ndarray
    """(N, K, 4) wxyz."""
    body_lin_vel_w: np.ndarray
    """(N, K, 3)."""
    body_ang_vel_w: np.ndarray
    """(N, K, 3)."""
    foot_contact: np.ndarray
    """(N, 2) bool: sole normal force above the threshold."""
    joint_torque: np.ndarray
    """(N, 29) actuator forces, N m."""
    com_pos_w: np.ndarray
    """(N, 3) whole-body centre of mass, m."""
    com_lin_vel_w: np.ndarray
    """(N, 3) centre-of-mass velocity, m/s."""

    @property
    def root_pos_w(self) -> np.ndarray:
        """(N, 3)."""
        return self.qpos[:, :3]

    @property
    def root_quat_w(self) -> np.ndarray:
        """(N, 4) wxyz."""
        return self.qpos[:, 3:7]

    @property
    def joint_pos(self) -> np.ndarray:
        """(N, 29)."""
        return self.qpos[:, 7:]

    @property
    def joint_vel(self) -> np.ndarray:
        """(N, 29)."""
        return self.qvel[:, 6:]


_HEADING_INV_CACHE: dict[tuple, np.ndarray] = {}
"""Last few ``heading_inv`` results by input content. One env step asks for the same two
root quaternions (robot, reference) 28 times across obs, rewards and metrics; computing
each once made an evaluation trial 25 % faster (session 34 profile)."""


def heading_inv(root_quat_w: np.ndarray) -> np.ndarray:
    """(N, 4) quaternion that undoes the root's yaw (heading frame = yaw-only root frame).

    Read-only: the result may be shared with other callers that passed equal quaternions.
    """
    key = (root_quat_w.shape, root_quat_w.dtype.str, root_quat_w.tobytes())
    out = _HEADING_INV_CACHE.get(key)
    if out is None:
        out = yaw_quat(-yaw_of(root_quat_w)).astype(root_quat_w.dtype)
        out.setflags(write=False)
        if len(_HEADING_INV_CACHE) >= 4:
            _HEADING_INV_CACHE.clear()
        _HEADING_INV_CACHE[key] = out
    return out


def to_local(pos_w: np.ndarray, root_pos_w: np.ndarray, root_quat_w: np.ndarray) -> np.ndarray:
    """Express points (N, K, 3) in the root heading frame: xy relative to the root, yaw removed.

    The height z is kept absolute, so lying and standing stay distinguishable.
    """
    rel = pos_w - np.concatenate([root_pos_w[:, :2], np.zeros_like(root_pos_w[:, :1])], 1)[:, None]
    return quat_rotate(heading_inv(root_quat_w)[:, None], rel)


def vec_to_local(v_w: np.ndarray, root_quat_w: np.ndarray) -> np.ndarray:
    """Rotate vectors (N, K, 3) into the root heading frame."""
    return quat_rotate(heading_inv(root_quat_w)[:, None], v_w)


def quat_to_local(q_w: np.ndarray, root_quat_w: np.ndarray) -> np.ndarray:
    """Remove the root's yaw from orientations (N, K, 4)."""
    h = heading_inv(root_quat_w)[:, None]
    return quat_mul(np.broadcast_to(h, q_w.shape), q_w)


def quat_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (...,) between wxyz quaternions a and b, rad."""
    d = quat_mul(quat_conj(a), b)
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))
