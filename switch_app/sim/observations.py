"""Observation terms and the layout record stored in checkpoints (layer: sim).

Actor (paper Sec. III-B): guidance = reference keypoints in the reference root's heading
frame and kappa; proprioception history of n steps = previous action, body-frame gravity,
joint positions (relative to the default pose) and velocities, root angular velocity. Our
additions, each switchable in ``ObsCfg``: reference joint positions, the root orientation
error (6D) and a lookahead (the reference some steps on: its joints and where its root goes,
seen from the current reference's root heading frame). The critic also sees privileged state
(robot keypoints, tracking errors, root linear velocity).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from switch_app.reference.frame import ReferenceFrame, quat_conj, quat_mul, yaw_of
from switch_app.sim.state import RobotState, gravity_b, to_local, vec_to_local


@dataclass(frozen=True)
class ObsCfg:
    """Observation layout switches and scales."""

    history: int = 3
    """n: steps of proprioception history (current step included)."""
    ref_joint_pos: bool = True
    """Add reference joint positions (29) to the guidance."""
    root_ori_error: bool = True
    """Add the reference root orientation in the robot root frame, as 2 rotation-matrix columns."""
    lookahead: tuple[int, ...] = ()
    """Policy steps ahead whose reference the actor also sees (joints, root pose); empty: none.

    The paper's actor sees the current target only. A crouch held in every standing skill
    (session 14) is a ready stance for whatever comes next; a lookahead tells what does."""
    kappa_scale: float = 0.1
    """kappa is fed as kappa * scale."""
    joint_vel_scale: float = 0.05
    ang_vel_scale: float = 0.25

    def __post_init__(self) -> None:
        steps = tuple(int(k) for k in self.lookahead)  # a JSON config gives a list
        if any(k < 1 for k in steps) or len(set(steps)) != len(steps):
            raise ValueError(
                f"ObsCfg.lookahead: expected distinct steps >= 1, got {self.lookahead}"
            )
        object.__setattr__(self, "lookahead", steps)


def quat_to_mat6(q: np.ndarray) -> np.ndarray:
    """First two columns (N, 6) of the rotation matrices of wxyz quaternions (N, 4)."""
    w, x, y, z = q.T
    c0 = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], 1)
    c1 = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], 1)
    return np.concatenate([c0, c1], axis=1)


def proprio(
    robot: RobotState, prev_action: np.ndarray, default_joint_pos: np.ndarray, cfg: ObsCfg
) -> np.ndarray:
    """One step of proprioception (N, 29 + 3 + 29 + 29 + 3)."""
    return np.concatenate(
        [
            prev_action,
            gravity_b(robot.root_quat_w),
            robot.joint_pos - default_joint_pos,
            robot.joint_vel * cfg.joint_vel_scale,
            robot.qvel[:, 3:6] * cfg.ang_vel_scale,
        ],
        axis=1,
    )


def guidance(robot: RobotState, ref: ReferenceFrame, cfg: ObsCfg) -> np.ndarray:
    """Return the reference guidance (N, 3K + 1 [+ 29] [+ 6])."""
    parts = [
        to_local(ref.body_pos_w, ref.root_pos_w, ref.root_quat_w).reshape(len(ref.frame), -1),
        (ref.kappa * cfg.kappa_scale)[:, None],
    ]
    if cfg.ref_joint_pos:
        parts.append(ref.joint_pos)
    if cfg.root_ori_error:
        parts.append(quat_to_mat6(quat_mul(quat_conj(robot.root_quat_w), ref.root_quat_w)))
    return np.concatenate(parts, axis=1)


def lookahead(ref: ReferenceFrame, aheads: list[ReferenceFrame]) -> np.ndarray:
    """Return the lookahead terms (N, 34 per frame ahead): joints, then root x, y, z, cos, sin.

    The root's x and y are in the current reference's heading frame (z absolute, as in
    ``to_local``); cos and sin are of its heading change since the current target.
    """
    parts = []
    yaw0 = yaw_of(ref.root_quat_w)
    for a in aheads:
        root = to_local(a.root_pos_w[:, None], ref.root_pos_w, ref.root_quat_w)[:, 0]
        dyaw = yaw_of(a.root_quat_w) - yaw0
        parts += [a.joint_pos, root, np.cos(dyaw)[:, None], np.sin(dyaw)[:, None]]
    return np.concatenate(parts, axis=1)


def privileged(robot: RobotState, ref: ReferenceFrame) -> np.ndarray:
    """Return critic-only state (N, 6K + 5): robot keypoints, errors, root vel, heights."""
    n = len(ref.frame)
    r = to_local(robot.body_pos_w, robot.root_pos_w, robot.root_quat_w)
    f = to_local(ref.body_pos_w, ref.root_pos_w, ref.root_quat_w)
    v = vec_to_local(robot.qvel[:, None, :3], robot.root_quat_w)[:, 0]
    h = np.stack([robot.root_pos_w[:, 2], ref.root_pos_w[:, 2]], 1)
    return np.concatenate([r.reshape(n, -1), (r - f).reshape(n, -1), v, h], axis=1)


def privileged_layout(num_keypoints: int) -> list[tuple[str, int]]:
    """Return the terms of :func:`privileged`, in order, as (name, size)."""
    return [
        ("robot_keypoints_local", 3 * num_keypoints),
        ("keypoint_error_local", 3 * num_keypoints),
        ("root_lin_vel_b", 3),
        ("heights", 2),
    ]


def layout(cfg: ObsCfg, num_keypoints: int, num_joints: int = 29) -> dict:
    """Return the actor observation layout (names and sizes, in order) for checkpoints."""
    g = [("ref_keypoints_local", 3 * num_keypoints), ("kappa", 1)]
    if cfg.ref_joint_pos:
        g.append(("ref_joint_pos", num_joints))
    if cfg.root_ori_error:
        g.append(("root_ori_error_mat6", 6))
    for k in cfg.lookahead:
        g += [(f"ahead{k}_joint_pos", num_joints), (f"ahead{k}_root", 5)]
    p = [
        ("prev_action", num_joints),
        ("gravity_b", 3),
        ("joint_pos_rel", num_joints),
        ("joint_vel", num_joints),
        ("root_ang_vel_b", 3),
    ]
    c = asdict(cfg)
    if not cfg.lookahead:  # the layout of every policy written before the lookahead existed
        del c["lookahead"]
    return {"cfg": c, "guidance": g, "proprio": p, "history": cfg.history}
