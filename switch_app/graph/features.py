"""Per-frame matching features and the paper's state distance d (layer: graph).

A frame's feature vector is ``[s_q * q, s_qd * qdot, s_p * p_hat]`` with q, qdot the 29 joint
positions / velocities and p_hat the tracked bodies' positions in the *local* frame: minus the
root's x-y position, rotated by the inverse root yaw, z (height above the floor) kept. The L1
distance between two feature vectors is then exactly

    d = s_q ||q_m - q_n||_1 + s_qd ||qdot_m - qdot_n||_1 + s_p ||p_m - p_n||_1,

which is invariant to global x-y translation and yaw. Clip frames and measured robot states
(qpos (36,), qvel (35,) through MuJoCo FK) go through the same :func:`local_features`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from switch_app.graph.config import GraphCfg
from switch_app.motion.clip import MotionClip
from switch_app.motion.library import MotionLibrary
from switch_app.robot import g1

NUM_JOINTS = 29


def tracked_bodies() -> tuple[str, ...]:
    """Return the bodies whose local positions enter the features (G1 config order)."""
    return g1.robot_cfg().tracked_bodies


def feature_dim(num_bodies: int | None = None) -> int:
    """Return D = 29 + 29 + 3 * num_bodies (100 for the 14 tracked G1 bodies)."""
    n = len(tracked_bodies()) if num_bodies is None else num_bodies
    return 2 * NUM_JOINTS + 3 * n


def yaw_from_quat_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """Return the heading (yaw about world z, rad) of wxyz quaternions (..., 4) -> (...).

    The heading is the direction of the horizontal part of ``(1 - u^2) x_b - u z_b``, with
    ``x_b``, ``z_b`` the body x and z axes in the world and ``u`` the world z of ``x_b``. Upright
    (u = 0) that is the yaw of ``x_b``. Lying on the back (u -> 1) or the front (u -> -1)
    ``x_b`` is nearly vertical and its yaw is set by a few degrees of roll: measured after
    500 N pushes, the reference the scheduler laid on the fallen robot by that yaw was turned
    50-90 deg from it (session 5). There the heading comes from the body's long axis ``z_b``
    instead: where the robot faced before it tipped over, on its back or its front. Pure pitch
    keeps the yaw exactly at any angle; the heading is well defined unless the body is near
    upside down (body z pointing down).
    """
    w, x, y, z = np.moveaxis(quat_wxyz, -1, 0)
    u = 2.0 * (x * z - w * y)  # world z of the body x axis
    c = 1.0 - u * u
    hx = c * (1.0 - 2.0 * (y * y + z * z)) - u * 2.0 * (x * z + w * y)
    hy = c * 2.0 * (x * y + w * z) - u * 2.0 * (y * z - w * x)
    return np.arctan2(hy, hx)


def local_body_positions(
    root_pos_w: np.ndarray,
    root_quat_w: np.ndarray,
    body_pos_w: np.ndarray,
    heading_offset: float = 0.0,
) -> np.ndarray:
    """Express body positions (T, K, 3) in the root's heading frame at floor level.

    Subtracts the root's x-y (not z) and rotates by the inverse root yaw, so the result is
    invariant to global x-y translation and yaw; heights stay absolute. ``heading_offset``
    (rad) turns that frame about z: the features of the same state read with another heading.
    """
    yaw = yaw_from_quat_wxyz(root_quat_w) + heading_offset  # (T,)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    dx = body_pos_w[..., 0] - root_pos_w[:, None, 0]
    dy = body_pos_w[..., 1] - root_pos_w[:, None, 1]
    # R_z(-yaw) @ (dx, dy): the inverse heading rotation.
    return np.stack([c * dx + s * dy, -s * dx + c * dy, body_pos_w[..., 2]], axis=-1)


def local_features(
    root_pos_w: np.ndarray,
    root_quat_w: np.ndarray,
    joint_pos: np.ndarray,
    joint_vel: np.ndarray,
    body_pos_w: np.ndarray,
    cfg: GraphCfg,
    heading_offset: float = 0.0,
) -> np.ndarray:
    """Return (T, D) features of root (T, 3) + (T, 4) wxyz, joints (T, 29), bodies (T, K, 3)."""
    p = local_body_positions(root_pos_w, root_quat_w, body_pos_w, heading_offset)
    p = p.reshape(len(joint_pos), -1)
    return np.concatenate(
        [cfg.joint_pos_scale * joint_pos, cfg.joint_vel_scale * joint_vel, cfg.body_pos_scale * p],
        axis=1,
    )


def clip_features(clip: MotionClip, cfg: GraphCfg) -> np.ndarray:
    """Return (T, D) float64 features of every frame of a clip."""
    idx = [clip.body_index(b) for b in tracked_bodies()]
    return local_features(
        clip.root_pos_w,
        clip.root_quat_w,
        clip.joint_pos,
        clip.joint_vel,
        clip.body_pos_w[:, idx],
        cfg,
    )


def library_features(library: MotionLibrary, cfg: GraphCfg) -> np.ndarray:
    """Return (F, D) float32 features of all frames, skills concatenated in library order."""
    return np.concatenate([clip_features(c, cfg) for c in library.clips]).astype(np.float32)


def feature_distance(a: np.ndarray, b: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Return the paper's d between feature vectors (..., D) and (..., D): an L1 norm.

    ``weights`` (D,) scales each feature's term (None: all ones, d itself).
    """
    diff = np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))
    return (diff if weights is None else diff * weights).sum(axis=-1)


def feature_weights(dim: int, joint_vel: float) -> np.ndarray:
    """Return (D,) weights of d with the joint-velocity block (features q, qdot, p) scaled."""
    w = np.ones(dim)
    w[NUM_JOINTS : 2 * NUM_JOINTS] = joint_vel
    return w


def distance_terms(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Split d between two single feature vectors (D,) into its q, qdot and p terms."""
    diff = np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))
    n = NUM_JOINTS
    return {
        "joint_pos": float(diff[:n].sum()),
        "joint_vel": float(diff[n : 2 * n].sum()),
        "body_pos": float(diff[2 * n :].sum()),
    }


class StateFeaturizer:
    """Compute features of measured robot states with MuJoCo FK; owns a reusable MjData."""

    def __init__(self, model: mujoco.MjModel, cfg: GraphCfg) -> None:
        self.model = model
        self.cfg = cfg
        self.data = mujoco.MjData(model)
        self.body_ids = g1.body_ids(model, tracked_bodies())

    def __call__(
        self, qpos: np.ndarray, qvel: np.ndarray, heading_offset: float = 0.0
    ) -> np.ndarray:
        """Return the (D,) feature of qpos (36,) (root pos, wxyz quat, joints) and qvel (35,).

        ``heading_offset`` (rad) reads the body positions in the heading frame turned by it.
        """
        qpos = np.asarray(qpos, np.float64)
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        body = self.data.xpos[self.body_ids][None]  # (1, K, 3)
        joint_vel = np.asarray(qvel, np.float64)[6:][None]  # free joint: 3 lin + 3 ang first
        return local_features(
            qpos[None, :3],
            qpos[None, 3:7],
            qpos[None, 7:],
            joint_vel,
            body,
            self.cfg,
            heading_offset,
        )[0]


def robot_state_features(
    qpos: np.ndarray, qvel: np.ndarray, model: mujoco.MjModel, cfg: GraphCfg
) -> np.ndarray:
    """Return the (D,) feature of one robot state; use :class:`StateFeaturizer` in loops."""
    return StateFeaturizer(model, cfg)(qpos, qvel)
