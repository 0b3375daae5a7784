"""LyingStartCfg: resets into lying reference frames start from a scattered, fallen-like pose."""

from __future__ import annotations

import dataclasses

import numpy as np
from conftest import make_synthetic_env

from switch_app.motion.builtin import builtin_library
from switch_app.reference.frame import FrameTable, quat_mul
from switch_app.reference.players import TrajectoryPlayer, single_skill_trajectory
from switch_app.sim.env import EnvCfg, LyingStartCfg, TrackingEnv

ON_BACK = np.array([np.cos(-np.pi / 4), 0.0, np.sin(-np.pi / 4), 0.0])
"""Pitch of -90 deg about y: the root's z axis points along world x (lying on the back)."""


def _lying_reference(env: TrackingEnv, rows: list[int]):
    ref = env.source.current()
    quat, body = ref.root_quat_w.copy(), ref.body_quat_w.copy()
    quat[rows] = quat_mul(ON_BACK, quat[rows])
    body[rows] = quat_mul(ON_BACK, body[rows])
    return dataclasses.replace(ref, root_quat_w=quat, body_quat_w=body)


def skill_env(skill: str, num_envs: int, seed: int, **cfg) -> TrackingEnv:
    """A built-in skill from its first frame in every env, no auto-reset (close it)."""
    lib = builtin_library()
    table = FrameTable(lib)
    s = [c.name for c in lib.clips].index(skill)
    player = TrajectoryPlayer(table, lambda rng: single_skill_trajectory(table, s, 0), num_envs)
    return TrackingEnv(EnvCfg(num_envs=num_envs, auto_reset=False, seed=seed, **cfg), player)


def _get_up_env(num_envs: int, lying: LyingStartCfg, seed: int) -> TrackingEnv:
    """Built-in get_up from its first (lying) frame in every env (close it)."""
    return skill_env("get_up", num_envs, seed, lying_start=lying)


def test_only_lying_rows_are_perturbed_within_limits():
    env = make_synthetic_env(4)
    try:
        ref = _lying_reference(env, [0, 1])
        ids = np.arange(4)
        clean_q, clean_v = env.reference_qpos_qvel(ref, ids)
        cfg = LyingStartCfg(joint_std=0.3, tilt_std=0.2, lift=0.08)
        env.cfg = dataclasses.replace(env.cfg, lying_start=cfg)
        q, v = env.reference_qpos_qvel(ref, ids)
        assert env.perturb_lying(q, v).tolist() == [True, True, False, False]
    finally:
        env.close()
    np.testing.assert_array_equal(q[2:], clean_q[2:])  # standing rows untouched
    np.testing.assert_array_equal(v[2:], clean_v[2:])
    assert np.all(np.abs(q[:2, 7:] - clean_q[:2, 7:]).max(1) > 0.1)
    assert np.all(q[:2, 7:] >= env.joint_lo - 1e-12) and np.all(q[:2, 7:] <= env.joint_hi + 1e-12)
    np.testing.assert_allclose(q[:2, 2], clean_q[:2, 2] + 0.08)
    np.testing.assert_allclose(np.linalg.norm(q[:2, 3:7], axis=1), 1.0)
    assert not np.allclose(q[:2, 3:7], clean_q[:2, 3:7])
    assert np.all(v[:2] == 0.0)


def test_off_by_default():
    env = make_synthetic_env(2)
    try:
        ref = _lying_reference(env, [0, 1])
        q, v = env.reference_qpos_qvel(ref, np.arange(2))
        assert not env.perturb_lying(q, v).any()
    finally:
        env.close()
    assert EnvCfg().lying_start.joint_std == 0.0
    np.testing.assert_array_equal(q[:, 7:], ref.joint_pos)


def test_perturbed_get_up_start_drops_onto_the_back_and_settles():
    """From get_up's first frame, scattered limbs and a lifted root fall back to the floor."""
    env = _get_up_env(8, LyingStartCfg(0.3, 0.2), seed=3)
    try:
        start = env.robot_state().qpos.copy()
        for _ in range(50):  # 1 s of PD on the (near-still) reference
            _, _, _, extras = env.step(np.zeros((8, 29)))
        st = env.robot_state()
    finally:
        env.close()
    assert np.all(np.isfinite(st.qpos))
    assert np.all(st.root_pos_w[:, 2] < start[:, 2])  # it dropped
    assert np.all(st.root_pos_w[:, 2] < 0.25)  # and lies on the floor, not bounced up
    assert np.all(np.abs(st.qvel[:, :3]).max(1) < 0.5)  # nearly still after a second


def test_anchor_tilt_is_zero_on_the_reference_and_ends_a_lying_robot():
    """The anchor-tilt termination: off by default, 0 at RSI, > 1 for lying vs upright."""
    env = make_synthetic_env(2)
    try:
        ref = env.source.current()
        robot = env.robot_state()
        np.testing.assert_allclose(env.anchor_tilt(robot, ref), 0.0, atol=1e-6)
        _, reasons = env._failures(robot, ref)
        assert "anchor_tilt" not in reasons  # off by default
        lying = _lying_reference(env, [0])  # env 0's reference lies on its back
        env.cfg = dataclasses.replace(
            env.cfg, termination=dataclasses.replace(env.cfg.termination, anchor_tilt_threshold=1.0)
        )
        tilt = env.anchor_tilt(robot, lying)
        failed, reasons = env._failures(robot, lying)
    finally:
        env.close()
    assert tilt[0] > 1.3 and tilt[1] < 1e-6  # 90 deg: |g - g'| = sqrt(2)
    assert reasons["anchor_tilt"].tolist() == [True, False] and failed[0] and not failed[1]


def test_anchor_tilt_waits_out_a_buffer_and_the_grace_after_it():
    env = make_synthetic_env(1)
    try:
        term = dataclasses.replace(
            env.cfg.termination, anchor_tilt_threshold=1.0, tilt_grace_steps=3
        )
        env.cfg = dataclasses.replace(env.cfg, termination=term)
        robot, lying = env.robot_state(), _lying_reference(env, [0])
        in_buffer = dataclasses.replace(lying, kappa=np.array([2]))
        seen = [env._failures(robot, in_buffer)[1]["anchor_tilt"][0]]
        seen += [env._failures(robot, lying)[1]["anchor_tilt"][0] for _ in range(4)]
    finally:
        env.close()
    assert seen == [False, False, False, True, True]  # 3 settled steps after the buffer


def test_perturbed_lying_starts_get_time_to_settle_before_they_can_fail():
    """Starts that exceed the keypoint threshold cannot fail in their first 0.5 s."""
    env = _get_up_env(16, LyingStartCfg(0.2, 0.15, settle_steps=25), seed=5)
    env.termination_threshold = 0.1  # below the scattered limbs' start error (0.1-0.2 m)
    try:
        start_err = env.tracking_errors(env.robot_state(), env.source.current())["mpbpe"]
        failed_early = np.zeros(16, bool)
        for _ in range(25):
            _, _, done, extras = env.step(np.zeros((16, 29)))
            failed_early |= done & ~extras["time_outs"]
        after = extras["errors"]["mpbpe"]
    finally:
        env.close()
    assert (start_err > env.termination_threshold).any()  # would have failed at once
    assert not failed_early.any()
    assert np.median(after) < np.median(start_err)  # PD pulls the limbs back meanwhile


def test_root_sink_ends_only_a_robot_below_a_still_raised_reference():
    """sink_threshold: off by default; counts below a still reference above 0.3 m only."""
    env = make_synthetic_env(4)
    try:
        robot, ref = env.robot_state(), env.source.current()
        assert "root_sink" not in env._failures(robot, ref)[1]  # off by default
        term = dataclasses.replace(env.cfg.termination, sink_threshold=0.12)
        env.cfg = dataclasses.replace(env.cfg, termination=term)
        z = robot.root_pos_w[:, 2]
        ref_z = z + np.array([0.2, 0.2, 0.2, 0.05])  # envs 0-2 sit 0.2 m low, env 3 0.05 m
        ref_z[2] = 0.25  # env 2's reference is near the floor (lying down, getting up)
        qpos = robot.qpos.copy()
        qpos[2, 2] = 0.05  # and its robot lower still
        robot = dataclasses.replace(robot, qpos=qpos)
        root = ref.root_pos_w.copy()
        root[:, 2] = ref_z
        com_vel = np.zeros_like(ref.com_lin_vel_w)
        com_vel[1, 2] = 0.5  # env 1's reference rises fast: a lagging rise is not a sink
        sunk = dataclasses.replace(ref, root_pos_w=root, com_lin_vel_w=com_vel)
        _, reasons = env._failures(robot, sunk)
        in_buffer = dataclasses.replace(sunk, kappa=np.array([2, 0, 0, 0]))
        waits = [env._failures(robot, in_buffer)[1]["root_sink"][0]]  # buffer: its target shows
        waits += [env._failures(robot, sunk)[1]["root_sink"][0] for _ in range(26)]
    finally:
        env.close()
    assert reasons["root_sink"].tolist() == [True, False, False, False]
    assert waits == [False] * 25 + [True, True]  # tilt_grace_steps (25) after the buffer
