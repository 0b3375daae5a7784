"""TrackingEnv: build, reset, step shapes, RSI matches the reference, no NaNs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import make_synthetic_env


@pytest.fixture(scope="module")
def env():
    e = make_synthetic_env(4)
    yield e
    e.close()


def test_reset_state_matches_reference(env):
    env.reset_all()
    errs = env.tracking_errors(env.robot_state(), env.source.current())
    assert np.all(errs["mpbpe"] < 1e-4) and np.all(errs["mpjpe"] < 1e-6)


def test_step_shapes_and_finite(env):
    obs = env.reset_all()
    layout = env.obs_layout()
    d = sum(n for _, n in layout["guidance"]) + layout["history"] * sum(
        n for _, n in layout["proprio"]
    )
    assert obs.shape == (4, d)
    obs, rew, done, extras = env.step(np.zeros((4, 29)))
    assert obs.shape == (4, d) and rew.shape == (4,) and done.shape == (4,)
    assert extras["critic"].shape[0] == 4
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
    # One step after RSI the robot still tracks closely and the reward is near its maximum.
    assert np.all(extras["errors"]["mpbpe"] < 0.02)
    assert np.all(rew > 0.9 * 0.02 * 9.8)


def test_time_out_at_end_of_reference():
    """A 20-frame reference ends before the PD-only robot can fall: a time-out, not a failure."""
    env = make_synthetic_env(2, frames=20)
    for k in range(19):
        _, _, done, extras = env.step(np.zeros((2, 29)))
        assert done.any() == (k == 18)
    assert extras["time_outs"].all() and not any(v.any() for v in extras["reasons"].values())
    env.close()


def _turn_on(env, reason: str, **termination):
    """Reset, check ``reason`` is off by default, then turn it on; return (robot, reference)."""
    env.reset_all()
    robot, ref = env.robot_state(), env.source.current()
    assert reason not in env._failures(robot, ref)[1]
    term = dataclasses.replace(env.cfg.termination, tilt_grace_steps=0, **termination)
    env.cfg = dataclasses.replace(env.cfg, termination=term)
    return robot, ref


def test_foot_height_ends_a_foot_left_on_the_floor_under_a_raised_reference():
    """foot_height_threshold: off by default; a raised reference's lifted foot left down ends."""
    env = make_synthetic_env(3)
    try:
        robot, ref = _turn_on(env, "foot_height", foot_height_threshold=0.25)
        assert not env._failures(robot, ref)[1]["foot_height"].any()  # on the reference
        right = env._groups["feet"][1]
        body = ref.body_pos_w.copy()
        body[:, right, 2] += [0.30, 0.20, 0.30]  # the reference kicks; the robot's foot stays
        root = ref.root_pos_w.copy()
        root[2, 2] = 0.2  # env 2's reference lies on the floor: its feet are not checked
        kicked = dataclasses.replace(ref, body_pos_w=body, root_pos_w=root)
        _, reasons = env._failures(robot, kicked)
    finally:
        env.close()
    assert reasons["foot_height"].tolist() == [True, False, False]


def test_swing_contact_ends_a_foot_kept_down_through_the_references_swing():
    """swing_contact_steps: off by default; counted per foot on consecutive steps."""
    env = make_synthetic_env(3)
    try:
        robot, ref = _turn_on(env, "swing_contact", swing_contact_steps=3)
        planted = dataclasses.replace(robot, foot_contact=np.ones((3, 2), bool))
        contact = np.ones((3, 2), bool)
        contact[:, 1] = False  # the reference swings its right foot in every env
        root = ref.root_pos_w.copy()
        root[2, 2] = 0.2  # env 2's reference lies on the floor: not checked
        swing = dataclasses.replace(ref, contact=contact, root_pos_w=root)
        lifted = planted.foot_contact.copy()
        lifted[1, 1] = False  # env 1 lifts its right foot on the 3rd step
        hits = []
        for k in range(5):
            r = planted if k != 2 else dataclasses.replace(planted, foot_contact=lifted)
            hits.append(env._failures(r, swing)[1]["swing_contact"].tolist())
        env._reset(np.array([0]))
        after_reset = env._failures(planted, swing)[1]["swing_contact"].tolist()
    finally:
        env.close()
    # env 0 keeps the foot down: ends on its 4th step; env 1's count restarts after its lift.
    assert hits == [[False] * 3] * 3 + [[True, False, False]] * 2
    assert after_reset == [False, False, False]
