"""StanceStartCfg: resets into standing frames can start with the feet closer or wider apart."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from test_lying_start import ON_BACK, skill_env

from switch_app.reference.frame import quat_mul
from switch_app.robot import g1
from switch_app.sim.env import EnvCfg, StanceStartCfg, TrackingEnv


def _stand_env(num_envs: int, stance: StanceStartCfg, seed: int = 0) -> TrackingEnv:
    """Built-in stand from its first frame (both feet down) in every env (close it)."""
    return skill_env("stand", num_envs, seed, stance_start=stance)


def _feet(env: TrackingEnv, qpos: np.ndarray) -> tuple[float, float]:
    """(gap between the ankles along the root's y, lowest sole point z) of a pose, m."""
    d = mujoco.MjData(env.model)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(env.model, d)
    left, right = (env.model.body(n).id for n in env.robot_cfg.feet)
    gap = float(d.xpos[left, 1] - d.xpos[right, 1])
    return gap, g1.lowest_foot_point(env.model, d, env.robot_cfg)


def test_off_by_default_and_standing_rows_keep_their_stance():
    assert EnvCfg().stance_start.prob == 0.0
    env = _stand_env(2, StanceStartCfg())
    try:
        ref = env.source.current()
        q, _ = env.reference_qpos_qvel(ref, np.arange(2))
        clean = q.copy()
        assert not env.perturb_stance(q, ref, np.arange(2)).any()
    finally:
        env.close()
    np.testing.assert_array_equal(q, clean)


def test_rolled_in_legs_bring_the_feet_together_with_the_soles_on_the_floor():
    env = _stand_env(4, StanceStartCfg(prob=1.0, roll=(-0.12, -0.12)))
    try:
        ref = env.source.current()
        contact = ref.contact.copy()
        contact[2, 1] = False  # row 2: the right foot is in the air
        quat = ref.root_quat_w.copy()
        quat[3] = quat_mul(ON_BACK, quat[3])  # row 3: lying
        ref = dataclasses.replace(ref, contact=contact, root_quat_w=quat)
        ids = np.arange(4)
        q, _ = env.reference_qpos_qvel(ref, ids)
        clean = q.copy()
        hit = env.perturb_stance(q, ref, ids)
        (gap0, low0), (gap1, low1) = _feet(env, clean[0]), _feet(env, q[0])
    finally:
        env.close()
    assert hit.tolist() == [True, True, False, False]
    np.testing.assert_array_equal(q[2:], clean[2:])
    assert 0.23 < gap0 < 0.245 and 0.10 < gap1 < 0.13  # 0.24 m -> the 0.11-0.12 m v107 got up in
    assert abs(low1 - low0) < 1e-9  # lowered onto the floor, not sunk into it or left above
    assert q[0, 2] < clean[0, 2]
    np.testing.assert_allclose(q[1], q[0])  # the same roll draws the same pose


def test_a_perturbed_stance_stands_under_pd():
    """The rolled-in start is a pose the robot can stand in: no fall in 1 s of zero action."""
    env = _stand_env(2, StanceStartCfg(prob=1.0, roll=(-0.12, 0.04)), seed=1)
    try:
        env.reset_all()
        for _ in range(50):
            env.step(np.zeros((2, 29)))
        z = env.robot_state().qpos[:, 2]
    finally:
        env.close()
    assert np.all(z > 0.7)
