"""Reward terms on hand-built states: zero error gives the maximum; local terms ignore x-y/yaw."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_synthetic_clip

from switch_app.motion.library import MotionLibrary
from switch_app.reference.frame import FrameTable, ReferenceFrame, apply_planar
from switch_app.sim import rewards as R
from switch_app.sim.state import RobotState


@pytest.fixture(scope="module")
def ref():
    table = FrameTable(MotionLibrary("t", (make_synthetic_clip("a", 20),)))
    return table.gather(np.arange(0, 20, 5))  # N = 4


def robot_from(ref: ReferenceFrame, contact=None) -> RobotState:
    n = len(ref.frame)
    qpos = np.concatenate([ref.root_pos_w, ref.root_quat_w, ref.joint_pos], 1).astype(np.float64)
    qvel = np.zeros((n, 35))
    qvel[:, 6:] = ref.joint_vel
    return RobotState(
        qpos=qpos,
        qvel=qvel,
        body_pos_w=ref.body_pos_w.astype(np.float64),
        body_quat_w=ref.body_quat_w.astype(np.float64),
        body_lin_vel_w=ref.body_lin_vel_w.astype(np.float64),
        body_ang_vel_w=ref.body_ang_vel_w.astype(np.float64),
        foot_contact=ref.contact if contact is None else contact,
        joint_torque=np.zeros((n, 29)),
        com_pos_w=ref.com_pos_w.astype(np.float64),
        com_lin_vel_w=ref.com_lin_vel_w.astype(np.float64),
    )


def ctx(n, groups=None):
    return R.RewardContext(
        action=np.zeros((n, 29)),
        prev_action=np.zeros((n, 29)),
        joint_lo=-np.ones(29) * 3,
        joint_hi=np.ones(29) * 3,
        vel_limit=np.ones(29) * 30,
        torque_limit=np.ones(29) * 100,
        groups=groups
        or {
            "upper": np.arange(7, 14),
            "lower": np.array([0, 1, 2, 4, 5]),
            "feet": np.array([3, 6]),
            "vr": np.array([10, 13, 14]),
        },
    )


def test_zero_error_gives_every_task_weight(ref):
    robot = robot_from(ref)
    total, parts = R.compute_rewards(R.RewardCfg(), robot, ref, ctx(4), penalty_scale=1.0)
    for name, term in R.default_terms().items():
        if term.kind == "task":
            np.testing.assert_allclose(parts[name], term.weight, rtol=1e-5, err_msg=name)
        else:
            np.testing.assert_allclose(parts[name], 0.0, atol=1e-9, err_msg=name)
    task_sum = sum(t.weight for t in R.default_terms().values() if t.kind == "task")
    np.testing.assert_allclose(total, task_sum, rtol=1e-5)


def test_local_terms_invariant_to_global_xy_and_yaw(ref):
    # Robot = reference moved by yaw 1.1 rad and 3 m: every task term is still maximal.
    moved = apply_planar(ref, np.full(4, 1.1), np.tile([3.0, -2.0], (4, 1)))
    robot = robot_from(moved)
    _, parts = R.compute_rewards(R.RewardCfg(), robot, ref, ctx(4), penalty_scale=1.0)
    for name, term in R.default_terms().items():
        if term.kind == "task":
            np.testing.assert_allclose(parts[name], term.weight, rtol=1e-4, err_msg=name)


def test_known_offset_gives_known_kernel(ref):
    # Shift every keypoint up by 0.1 m: feet mse = 0.01 m^2 -> exp(-0.01 / 0.03).
    robot = robot_from(ref)
    robot = RobotState(**{**robot.__dict__, "body_pos_w": robot.body_pos_w + [0, 0, 0.1]})
    v = R.body_pos_local_error_exp(robot, ref, ctx(4), group="feet", sigma=0.03)
    np.testing.assert_allclose(v, np.exp(-0.01 / 0.03), rtol=1e-5)


def test_contact_mismatch_and_penalties(ref):
    wrong = ~ref.contact
    robot = robot_from(ref, contact=wrong)
    # Both feet wrong: exp(-1.0 * 2).
    np.testing.assert_allclose(R.foot_contact_match_exp(robot, ref, ctx(4), lam=1.0), np.exp(-2))
    c = ctx(4)
    c = R.RewardContext(**{**c.__dict__, "action": np.ones((4, 29))})
    np.testing.assert_allclose(R.action_rate_l2(robot, ref, c), 29.0)
    c = R.RewardContext(**{**c.__dict__, "joint_hi": robot.joint_pos.max(0) - 0.1})
    assert np.all(R.joint_pos_limit(robot, ref, c) > 0)


def test_disabled_term_and_penalty_scale(ref):
    robot = robot_from(ref)
    terms = {**R.default_terms(), "foot_contact": None}
    c = ctx(4)
    c = R.RewardContext(**{**c.__dict__, "action": np.ones((4, 29))})
    _, parts = R.compute_rewards(R.RewardCfg(terms=terms), robot, ref, c, penalty_scale=0.1)
    assert "foot_contact" not in parts
    np.testing.assert_allclose(parts["action_rate"], -0.5 * 0.1 * 29)


def test_root_height_is_off_by_default_and_sharp_when_on(ref):
    # The whole robot 5 cm down: off (weight 0) the term adds nothing; on, it adds
    # weight * exp(-0.05^2 / sigma).
    robot = robot_from(ref)
    down = RobotState(
        **{
            **robot.__dict__,
            "qpos": robot.qpos - np.r_[0, 0, 0.05, np.zeros(33)],
            "body_pos_w": robot.body_pos_w - [0, 0, 0.05],
        }
    )
    assert R.default_terms()["root_height"].weight == 0.0
    total, parts = R.compute_rewards(R.RewardCfg(), down, ref, ctx(4), penalty_scale=1.0)
    np.testing.assert_allclose(parts["root_height"], 0.0)
    np.testing.assert_allclose(R.root_height_error_exp(robot, ref, ctx(4), sigma=0.01), 1.0)
    np.testing.assert_allclose(
        R.root_height_error_exp(down, ref, ctx(4), sigma=0.01), np.exp(-0.0025 / 0.01), rtol=1e-6
    )
    on = R.RewardTerm(R.root_height_error_exp, 2.0, {"sigma": 0.01})
    cfg = R.RewardCfg(terms={**R.default_terms(), "root_height": on})
    total_on, _ = R.compute_rewards(cfg, down, ref, ctx(4), penalty_scale=1.0)
    np.testing.assert_allclose(total_on - total, 2.0 * np.exp(-0.25), rtol=1e-5)
