"""Balance prior: no correction on the reference, the right sign off it, gated when lying."""

from __future__ import annotations

import dataclasses

import numpy as np
from conftest import make_synthetic_clip
from test_rewards import robot_from

from switch_app.motion.library import MotionLibrary
from switch_app.reference.frame import FrameTable, apply_planar, keypoint_names
from switch_app.robot import g1
from switch_app.sim.prior import BalancePriorCfg, balance_correction, prior_index


def _setup():
    table = FrameTable(MotionLibrary("t", (make_synthetic_clip("a", 20),)))
    ref = table.gather(np.arange(4))
    c = g1.robot_cfg()
    return ref, prior_index(c.joint_names, keypoint_names(c), c.feet)


def test_zero_on_reference_and_invariant_to_yaw():
    ref, idx = _setup()
    robot = robot_from(apply_planar(ref, np.full(4, 0.8), np.tile([2.0, 1.0], (4, 1))))
    np.testing.assert_allclose(balance_correction(robot, ref, idx, BalancePriorCfg()), 0, atol=1e-5)


def test_com_ahead_raises_ankle_pitch_targets():
    ref, idx = _setup()
    robot = robot_from(ref)
    robot = type(robot)(**{**robot.__dict__, "com_pos_w": robot.com_pos_w + [0.01, 0, 0]})
    cfg = BalancePriorCfg(com_gain=20.0)
    d = balance_correction(robot, ref, idx, cfg)
    np.testing.assert_allclose(d[:, idx.ankle_pitch], 0.2, atol=1e-5)  # 20 rad/m * 0.01 m
    others = np.delete(d, idx.ankle_pitch, axis=1)
    np.testing.assert_allclose(others, 0, atol=1e-5)


def test_gated_off_when_reference_is_low():
    ref, idx = _setup()
    robot = robot_from(ref)
    robot = type(robot)(**{**robot.__dict__, "com_pos_w": robot.com_pos_w + [0.05, 0.05, 0]})
    cfg = BalancePriorCfg(min_root_height=2.0)  # every reference frame counts as "not upright"
    np.testing.assert_allclose(balance_correction(robot, ref, idx, cfg), 0)


def test_stance_support_ignores_the_swing_foot_and_spares_its_ankle():
    ref, idx = _setup()
    robot = robot_from(ref)
    contact = np.zeros((4, 2), bool)
    contact[:, 0] = True  # the reference stands on its left foot
    one_leg = dataclasses.replace(ref, contact=contact)
    body = robot.body_pos_w.copy()
    body[:, idx.feet[1], 1] += 0.2  # the robot's swing foot 0.2 m off the reference's
    swing_off = dataclasses.replace(robot, body_pos_w=body)
    feet, stance = BalancePriorCfg(support="feet"), BalancePriorCfg(support="stance")
    # Mean of both feet: the swing foot reads as a 0.1 m COM error, clipped, on both ankles.
    d = balance_correction(swing_off, one_leg, idx, feet)
    np.testing.assert_allclose(d[:, idx.ankle_roll], feet.max_correction, atol=1e-6)
    np.testing.assert_allclose(balance_correction(swing_off, one_leg, idx, stance), 0, atol=1e-5)
    # A real COM error is corrected on the stance ankle alone.
    ahead = dataclasses.replace(swing_off, com_pos_w=swing_off.com_pos_w + [0.01, 0, 0])
    d = balance_correction(ahead, one_leg, idx, stance)
    np.testing.assert_allclose(d[:, idx.ankle_pitch], [[0.2, 0.0]] * 4, atol=1e-5)
    # Both feet down (or both up): the same as "feet".
    both = dataclasses.replace(robot, com_pos_w=robot.com_pos_w + [0.01, 0, 0])
    np.testing.assert_allclose(
        balance_correction(both, ref, idx, stance), balance_correction(both, ref, idx, feet)
    )


def test_one_leg_scale_acts_on_one_leg_frames_only():
    ref, idx = _setup()
    robot = robot_from(ref)
    ahead = dataclasses.replace(robot, com_pos_w=robot.com_pos_w + [0.01, 0, 0])
    contact = np.ones((4, 2), bool)
    contact[:2, 1] = False  # frames 0-1 on the left foot, 2-3 on both
    mixed = dataclasses.replace(ref, contact=contact)
    cfg = BalancePriorCfg(support="stance", one_leg_scale=0.5)
    d = balance_correction(ahead, mixed, idx, cfg)
    np.testing.assert_allclose(d[:, idx.ankle_pitch], [[0.1, 0], [0.1, 0], [0.2, 0.2], [0.2, 0.2]])
    # "feet" support never sees one leg: the scale does nothing.
    feet = dataclasses.replace(cfg, support="feet")
    np.testing.assert_allclose(balance_correction(ahead, mixed, idx, feet)[:, idx.ankle_pitch], 0.2)


def test_unknown_support_is_named():
    import pytest

    ref, idx = _setup()
    with pytest.raises(ValueError, match="balance_prior.support"):
        balance_correction(robot_from(ref), ref, idx, BalancePriorCfg(support="hips"))
