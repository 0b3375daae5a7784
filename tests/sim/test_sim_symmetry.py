"""Observation mirror: a mirrored robot on a symmetric reference sees the mirrored observation."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_synthetic_env

from switch_app.robot.symmetry import PSEUDO_SIGN, VEC_SIGN
from switch_app.sim.env import TrackingEnv
from switch_app.sim.symmetry import actor_terms, env_mirrors, group_mirror


def mirror_state(env: TrackingEnv, qpos: np.ndarray, qvel: np.ndarray):
    """Mirror image of a free-floating G1 state (y -> -y, left <-> right)."""
    m = env.mirror
    mq = qpos.copy()
    mq[1] = -qpos[1]
    w, x, y, z = qpos[3:7]
    mq[3:7] = [w, -x, y, -z]  # reflection of a rotation: M R M
    mq[7:] = m.joints(qpos[7:])
    mv = qvel.copy()
    mv[:3] = qvel[:3] * VEC_SIGN
    mv[3:6] = qvel[3:6] * PSEUDO_SIGN
    mv[6:] = m.joints(qvel[6:])
    return mq, mv


@pytest.fixture(scope="module")
def env():
    # The synthetic clip (default pose, both shoulders swinging together) is its own mirror.
    e = make_synthetic_env(2)
    yield e
    e.close()


def test_mirrored_robot_sees_mirrored_observations(env):
    env.reset_all()
    rng = np.random.default_rng(0)
    robot = env.robot_state()
    q, v = robot.qpos[0].copy(), robot.qvel[0].copy()
    q[7:] += rng.normal(0, 0.05, 29)
    q[2] += 0.01
    v[:] = rng.normal(0, 0.2, len(v))
    mq, mv = mirror_state(env, q, v)
    env.set_state(np.arange(2), np.stack([q, mq]), np.stack([v, mv]))
    actor_m, critic_m = env_mirrors(env)
    for _ in range(4):  # fill the proprioception history
        a = rng.normal(0, 0.3, 29)
        obs, _, _, ex = env.step(np.stack([a, env.mirror.joints(a)]))
    # MuJoCo's contact solver is symmetric only up to its tolerance: a joint velocity may
    # differ by ~0.05 rad/s (0.0025 after the 0.05 scale) after four steps on the floor.
    for got, want in ((obs[1], actor_m(obs[0])), (ex["critic"][1], critic_m(ex["critic"][0]))):
        np.testing.assert_allclose(got, want, atol=5e-3)
        assert np.median(np.abs(got - want)) < 1e-4
    # ... and the check is not vacuous: the state is far from symmetric itself.
    assert np.abs(obs[0] - obs[1]).max() > 0.05


def test_mirror_is_an_involution(env):
    actor_m, critic_m = env_mirrors(env)
    x = np.random.default_rng(1).normal(size=(3, len(actor_m.perm)))
    np.testing.assert_allclose(actor_m(actor_m(x)), x)
    y = np.random.default_rng(2).normal(size=(3, len(critic_m.perm)))
    np.testing.assert_allclose(critic_m(critic_m(y)), y)


def test_unknown_term_is_refused(env):
    with pytest.raises(ValueError, match="no mirror rule"):
        group_mirror([("mystery", 3)], env.mirror)
    layout = env.obs_layout()
    assert len(actor_terms(layout)) == len(layout["guidance"]) + 3 * len(layout["proprio"])


def test_a_lookahead_layout_mirrors_too():
    from switch_app.sim.observations import ObsCfg

    e = make_synthetic_env(1, obs=ObsCfg(lookahead=(5, 20)))
    try:
        actor_m, critic_m = env_mirrors(e)
        obs, critic = e.observations()
        assert len(actor_m.perm) == obs.shape[1] and len(critic_m.perm) == critic.shape[1]
        x = np.random.default_rng(3).normal(size=(2, len(actor_m.perm)))
        np.testing.assert_allclose(actor_m(actor_m(x)), x)
    finally:
        e.close()
