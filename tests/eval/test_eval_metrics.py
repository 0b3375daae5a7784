"""Table I metrics on hand-built trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from switch_app.eval import metrics as m
from switch_app.reference.frame import quat_mul, quat_rotate, yaw_quat
from switch_app.sim.rewards import RewardCfg


def _walk(T: int = 6, K: int = 4, seed: int = 0) -> dict[str, np.ndarray]:
    """A random-looking but smooth reference: K keypoints around a root moving along x."""
    rng = np.random.default_rng(seed)
    t = np.arange(T)[:, None]
    root = np.concatenate([0.02 * t, np.zeros((T, 1)), np.full((T, 1), 0.8)], 1)
    body = root[:, None] + rng.normal(0, 0.2, (1, K, 3)) + 0.01 * np.sin(t)[:, :, None]
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (T, 1))
    q = 0.1 * np.sin(0.3 * t + np.arange(29)[None])
    return {"root": root, "body": body, "quat": quat, "q": q}


def _trace(robot: dict, ref: dict, reward=None, imitating=None) -> m.TrackingTrace:
    T = len(ref["root"])
    return m.TrackingTrace(
        robot_body_pos_w=robot["body"],
        ref_body_pos_w=ref["body"],
        robot_root_pos_w=robot["root"],
        robot_root_quat_w=robot["quat"],
        ref_root_pos_w=ref["root"],
        ref_root_quat_w=ref["quat"],
        robot_joint_pos=robot["q"],
        ref_joint_pos=ref["q"],
        reward=np.zeros(T) if reward is None else reward,
        imitating=np.ones(T, bool) if imitating is None else imitating,
    )


def test_eval_identical_trajectories_give_zero_error():
    ref = _walk()
    errs = m.per_frame_errors(_trace(ref, ref))
    for name in m.METRIC_NAMES:
        np.testing.assert_allclose(errs[name], 0.0, atol=1e-12, err_msg=name)
    assert errs["mpjve"].shape == (5,) and errs["mpbae"].shape == (4,)


def test_eval_global_offset_only_changes_global_error():
    ref = _walk()
    off = np.array([0.03, 0.04, 0.0])  # |off| = 0.05 m
    robot = {**ref, "body": ref["body"] + off, "root": ref["root"] + off}
    errs = m.per_frame_errors(_trace(robot, ref))
    np.testing.assert_allclose(errs["g_mpbpe"], 0.05)
    np.testing.assert_allclose(errs["mpbpe"], 0.0, atol=1e-12)  # invariant to global xy
    np.testing.assert_allclose(errs["mpbve"], 0.0, atol=1e-12)  # constant offset: no vel error


def test_eval_root_relative_error_is_yaw_invariant():
    ref = _walk()
    qy = yaw_quat(np.full(6, 1.3))
    robot = {
        **ref,
        "body": quat_rotate(qy[:, None], ref["body"]) + [1.0, -2.0, 0.0],
        "root": quat_rotate(qy, ref["root"]) + [1.0, -2.0, 0.0],
        "quat": quat_mul(qy, ref["quat"]),
    }
    errs = m.per_frame_errors(_trace(robot, ref))
    np.testing.assert_allclose(errs["mpbpe"], 0.0, atol=1e-9)
    assert np.all(errs["g_mpbpe"] > 0.5)


def test_eval_body_offset_relative_to_root_is_the_known_error():
    ref = _walk()
    robot = {**ref, "body": ref["body"] + [0.0, 0.0, 0.1]}  # every body 0.1 m higher, root not
    errs = m.per_frame_errors(_trace(robot, ref))
    np.testing.assert_allclose(errs["mpbpe"], 0.1)
    np.testing.assert_allclose(errs["g_mpbpe"], 0.1)


def test_eval_joint_position_error_known_offset():
    ref = _walk()
    q = ref["q"].copy()
    q[:, :10] += 0.29  # 10 of 29 joints off by 0.29 rad -> mean 0.29 * 10 / 29 = 0.1
    errs = m.per_frame_errors(_trace({**ref, "q": q}, ref))
    np.testing.assert_allclose(errs["mpjpe"], 0.1)


def test_eval_joint_velocity_error_hand_computed():
    robot = np.array([[0.0], [0.1], [0.3], [0.6]])  # dq = 0.1, 0.2, 0.3 rad/frame
    ref = np.array([[0.0], [0.1], [0.2], [0.3]])  # dq = 0.1, 0.1, 0.1
    # |dq - dq^| = 0, 0.1, 0.2 -> mean 0.1 rad/frame
    np.testing.assert_allclose(m.mpjve(robot, ref), [0.0, 0.1, 0.2])
    assert m.masked_mean(m.mpjve(robot, ref), np.ones(3, bool)) == pytest.approx(0.1)


def test_eval_body_velocity_and_acceleration_hand_computed():
    # one keypoint moving along x: robot x = 0.01 t^2, reference x = 0.01 t (t = 0..3)
    robot = (0.01 * np.array([0.0, 1.0, 4.0, 9.0]))[:, None, None] * [1.0, 0.0, 0.0]
    ref = (0.01 * np.array([0.0, 1.0, 2.0, 3.0]))[:, None, None] * [1.0, 0.0, 0.0]
    # dp = 0.01, 0.03, 0.05 vs 0.01, 0.01, 0.01 -> |.| = 0, 0.02, 0.04 m/frame
    np.testing.assert_allclose(m.mpbve(robot, ref), [0.0, 0.02, 0.04], atol=1e-12)
    # d2p = 0.02, 0.02 vs 0, 0 -> 0.02 m/frame^2
    np.testing.assert_allclose(m.mpbae(robot, ref), [0.02, 0.02], atol=1e-12)


def test_eval_failure_rule_is_strictly_above_half_a_metre_during_imitation():
    e = np.array([0.1, 0.5, 0.51, 0.2])
    assert m.FAIL_THRESHOLD == 0.5
    assert m.first_failure(e, np.ones(4, bool)) == 2  # 0.5 itself is not a failure
    assert m.first_failure(e, np.array([True, True, False, True])) is None  # e-stop frame
    assert m.first_failure(np.array([0.2, 0.3]), np.ones(2, bool)) is None


def test_eval_window_mask_needs_every_frame_of_the_difference():
    mask = np.array([True, True, False, True, True])
    np.testing.assert_array_equal(m.window_mask(mask, 0), mask)
    np.testing.assert_array_equal(m.window_mask(mask, 1), [True, False, False, True])
    np.testing.assert_array_equal(m.window_mask(mask, 2), [False, False, False])
    assert m.window_mask(mask[:2], 2).shape == (0,)


def test_eval_normalised_reward_uses_positive_task_weights():
    r_max = m.max_reward(RewardCfg())
    # 1.125 + 2.3625 + 1.8 + 0.5 + 0.5 + 0.5 + 0.75 + 0.5 + 1.8 (task terms; penalties excluded)
    assert r_max == pytest.approx(9.8375)
    np.testing.assert_allclose(m.normalised_reward(np.array([9.8375, 0.0]), r_max), [1.0, 0.0])


def test_eval_trace_sums_cut_at_failure_and_pool_by_frames():
    ref = _walk(T=4)
    robot = {**ref, "body": ref["body"] + [0.0, 0.0, 0.1]}
    tr = _trace(robot, ref, reward=np.array([9.8375, 0.0, 9.8375, 9.8375]))
    s = m.trace_sums(tr, 9.8375, upto=1)  # frames 0 and 1 count
    assert s["nr"] == pytest.approx((1.0, 2))
    assert s["mpbpe"][1] == 2 and s["mpbve"][1] == 1 and s["mpbae"][1] == 0
    full = m.trace_sums(tr, 9.8375)
    pooled = m.pooled_means([s, full])
    # NR over 2 + 4 frames: (1 + 3) / 6
    assert pooled["nr"] == pytest.approx(4 / 6)
    assert pooled["mpbpe"] == pytest.approx(0.1)


def test_eval_swings_under_way_at_the_start_are_left_out():
    # Left foot: in the air from frame 0 to 2 (under way at the start), again 5-6.
    # Right foot: on the floor, then in the air 3-7 to the end.
    ref_air = np.zeros((8, 2), bool)
    ref_air[0:3, 0] = ref_air[5:7, 0] = ref_air[3:, 1] = True
    begun = m.begun_swings(ref_air)
    assert begun[:, 0].tolist() == [False] * 5 + [True, True, False]
    assert begun[:, 1].tolist() == ref_air[:, 1].tolist()
    assert not m.begun_swings(np.ones((4, 2), bool)).any()  # never down: nothing begins


def test_eval_swing_air_counts_robot_lift_within_the_mask():
    ref_air = np.zeros((6, 2), bool)
    ref_air[2:5, 1] = True  # one right-foot swing of 3 frames
    shuffle = np.zeros((6, 2), bool)
    step = shuffle.copy()
    step[3:5, 1] = True  # lifts a frame late
    everything = np.ones(6, bool)
    assert m.swing_air(ref_air, shuffle, everything) == (0, 3)
    assert m.swing_air(ref_air, step, everything) == (2, 3)
    # The left foot in the air where the reference's is down does not count.
    assert m.swing_air(ref_air, step | np.array([[True, False]] * 6), everything) == (2, 3)
    cut = everything.copy()
    cut[4:] = False  # e.g. a failure at frame 3
    assert m.swing_air(ref_air, step, cut) == (1, 2)
