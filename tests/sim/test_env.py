"""TrackingEnv: build, reset, step shapes, RSI matches the reference, no NaNs."""

from __future__ import annotations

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
