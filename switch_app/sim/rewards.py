"""Reward terms of the paper's Table I with ASAP kernels (layer: sim).

Each task term is ``exp(-mean squared error / sigma)`` computed in the root heading frame
(global x-y and yaw removed; heights stay absolute), so it is invariant to where the
reference sits in the world. ``root_height`` (ours, off by default) is the root's height alone.
Every weight and sigma lives in :class:`RewardCfg`; a weight of ``None`` disables a term and a
term's name is its logging key. The env multiplies the weighted sum by the policy dt.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from switch_app.reference.frame import ReferenceFrame
from switch_app.sim.state import RobotState, quat_angle, quat_to_local, to_local, vec_to_local


@dataclass(frozen=True)
class RewardContext:
    """Per-step inputs besides robot and reference state."""

    action: np.ndarray
    """(N, 29) this step's raw policy action."""
    prev_action: np.ndarray
    """(N, 29) previous raw action."""
    joint_lo: np.ndarray
    """(29,) soft lower joint limits, rad."""
    joint_hi: np.ndarray
    """(29,) soft upper joint limits, rad."""
    vel_limit: np.ndarray
    """(29,) soft joint velocity limits, rad/s."""
    torque_limit: np.ndarray
    """(29,) soft torque limits, N m."""
    groups: dict[str, np.ndarray]
    """Keypoint index groups: upper, lower, feet, vr."""


Term = Callable[[RobotState, ReferenceFrame, RewardContext], np.ndarray]


def _local_pos(robot: RobotState, ref: ReferenceFrame) -> tuple[np.ndarray, np.ndarray]:
    return (
        to_local(robot.body_pos_w, robot.root_pos_w, robot.root_quat_w),
        to_local(ref.body_pos_w, ref.root_pos_w, ref.root_quat_w),
    )


def body_pos_local_error_exp(robot, ref, ctx, group: str, sigma: float) -> np.ndarray:
    """Keypoint position tracking of one group, heading frame."""
    r, f = _local_pos(robot, ref)
    idx = ctx.groups[group]
    mse = np.mean(np.sum((r[:, idx] - f[:, idx]) ** 2, axis=-1), axis=-1)
    return np.exp(-mse / sigma)


def body_pos_split_error_exp(robot, ref, ctx, sigma_upper: float, sigma_lower: float):
    """Mean of the upper-body and lower-body position kernels (ASAP's two sigmas)."""
    up = body_pos_local_error_exp(robot, ref, ctx, "upper", sigma_upper)
    lo = body_pos_local_error_exp(robot, ref, ctx, "lower", sigma_lower)
    return 0.5 * (up + lo)


def body_rot_local_error_exp(robot, ref, ctx, sigma: float) -> np.ndarray:
    """Keypoint orientation tracking: squared rotation angle, heading frame."""
    a = quat_angle(
        quat_to_local(robot.body_quat_w, robot.root_quat_w),
        quat_to_local(ref.body_quat_w, ref.root_quat_w),
    )
    return np.exp(-np.mean(a**2, axis=-1) / sigma)


def body_lin_vel_local_error_exp(robot, ref, ctx, sigma: float) -> np.ndarray:
    """Keypoint linear velocity tracking, heading frame."""
    e = vec_to_local(robot.body_lin_vel_w, robot.root_quat_w) - vec_to_local(
        ref.body_lin_vel_w, ref.root_quat_w
    )
    return np.exp(-np.mean(np.sum(e**2, -1), -1) / sigma)


def body_ang_vel_local_error_exp(robot, ref, ctx, sigma: float) -> np.ndarray:
    """Keypoint angular velocity tracking, heading frame."""
    e = vec_to_local(robot.body_ang_vel_w, robot.root_quat_w) - vec_to_local(
        ref.body_ang_vel_w, ref.root_quat_w
    )
    return np.exp(-np.mean(np.sum(e**2, -1), -1) / sigma)


def root_height_error_exp(robot, ref, ctx, sigma: float) -> np.ndarray:
    """Root (pelvis) height tracking in the world, a sharper kernel on what the body terms see.

    The keypoint terms keep z absolute, but their kernels are wide: every policy measured
    since v29 stands and moves 5-12 cm under the reference, knees bent, at a cost of about
    12 % of the reward per step (TRAINING.md, session 14), and E_g-mpbpe counts it. Not in
    the paper's table: weight 0 (off) unless a run sets it. Measured (session 42): at weight
    2 it left v123's crouch where it was over 3 M env steps.
    """
    return np.exp(-((robot.root_pos_w[:, 2] - ref.root_pos_w[:, 2]) ** 2) / sigma)


def joint_pos_error_exp(robot, ref, ctx, sigma: float) -> np.ndarray:
    """Joint angle tracking."""
    return np.exp(-np.mean((robot.joint_pos - ref.joint_pos) ** 2, -1) / sigma)


def joint_vel_error_exp(robot, ref, ctx, sigma: float) -> np.ndarray:
    """Joint velocity tracking."""
    return np.exp(-np.mean((robot.joint_vel - ref.joint_vel) ** 2, -1) / sigma)


def foot_contact_match_exp(robot, ref, ctx, lam: float) -> np.ndarray:
    """Foot-ground contact reward (FGR): exp(-lambda_c * sum_feet |c - c_ref|)."""
    return np.exp(-lam * np.sum(robot.foot_contact != ref.contact, axis=-1))


def joint_pos_limit(robot, ref, ctx) -> np.ndarray:
    """Sum of soft joint-limit violations, rad (a cost: give it a negative weight)."""
    q = robot.joint_pos
    return np.sum(np.clip(ctx.joint_lo - q, 0, None) + np.clip(q - ctx.joint_hi, 0, None), -1)


def joint_vel_limit(robot, ref, ctx) -> np.ndarray:
    """Sum of soft joint-velocity-limit violations, rad/s."""
    return np.sum(np.clip(np.abs(robot.joint_vel) - ctx.vel_limit, 0, None), -1)


def torque_limit(robot, ref, ctx) -> np.ndarray:
    """Sum of soft torque-limit violations, N m."""
    return np.sum(np.clip(np.abs(robot.joint_torque) - ctx.torque_limit, 0, None), -1)


def joint_torque_l2(robot, ref, ctx) -> np.ndarray:
    """Sum of squared joint torques, (N m)^2."""
    return np.sum(robot.joint_torque**2, -1)


def action_rate_l2(robot, ref, ctx) -> np.ndarray:
    """Sum of squared action changes."""
    return np.sum((ctx.action - ctx.prev_action) ** 2, -1)


@dataclass(frozen=True)
class RewardTerm:
    """A weighted term; ``kind`` is task, penalty or regularization (curriculum groups)."""

    func: Term
    weight: float
    params: dict = field(default_factory=dict)
    kind: str = "task"


@dataclass(frozen=True)
class RewardCfg:
    """Paper Table I weights; ASAP sigmas (m^2, rad^2, (m/s)^2 ...)."""

    terms: dict[str, RewardTerm | None] = field(default_factory=lambda: default_terms())
    """Name -> term; None disables a term."""
    termination: float = -200.0
    """Added once when an episode ends by failure (not by time-out)."""
    contact_force_threshold: float = 1.0
    """Sole force above which a foot counts as in contact, N."""


def default_terms() -> dict[str, RewardTerm | None]:
    """Return the paper's reward table."""
    return {
        "body_pos": RewardTerm(
            body_pos_split_error_exp, 1.125, {"sigma_upper": 0.03, "sigma_lower": 0.1}
        ),
        "feet_pos": RewardTerm(body_pos_local_error_exp, 2.3625, {"group": "feet", "sigma": 0.03}),
        "vr_3point": RewardTerm(body_pos_local_error_exp, 1.8, {"group": "vr", "sigma": 0.03}),
        "body_rot": RewardTerm(body_rot_local_error_exp, 0.5, {"sigma": 1.0}),
        "body_ang_vel": RewardTerm(body_ang_vel_local_error_exp, 0.5, {"sigma": 1.0}),
        "body_lin_vel": RewardTerm(body_lin_vel_local_error_exp, 0.5, {"sigma": 1.0}),
        "joint_pos": RewardTerm(joint_pos_error_exp, 0.75, {"sigma": 1.0}),
        "joint_vel": RewardTerm(joint_vel_error_exp, 0.5, {"sigma": 1.0}),
        "foot_contact": RewardTerm(foot_contact_match_exp, 1.8, {"lam": 1.0}),
        "root_height": RewardTerm(root_height_error_exp, 0.0, {"sigma": 0.01}),  # ours, off
        "joint_pos_limit": RewardTerm(joint_pos_limit, -10.0, kind="penalty"),
        "joint_vel_limit": RewardTerm(joint_vel_limit, -5.0, kind="penalty"),
        "torque_limit": RewardTerm(torque_limit, -5.0, kind="penalty"),
        "joint_torque": RewardTerm(joint_torque_l2, -1e-5, kind="regularization"),
        "action_rate": RewardTerm(action_rate_l2, -0.5, kind="regularization"),
    }


def compute_rewards(
    cfg: RewardCfg, robot: RobotState, ref: ReferenceFrame, ctx: RewardContext, penalty_scale: float
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Return the weighted reward (N,) before dt and each term's weighted value for logging."""
    total = np.zeros(len(robot.qpos))
    parts: dict[str, np.ndarray] = {}
    for name, term in cfg.terms.items():
        if term is None:
            continue
        scale = 1.0 if term.kind == "task" else penalty_scale
        v = term.weight * scale * term.func(robot, ref, ctx, **term.params)
        parts[name] = v
        total += v
    return total, parts
