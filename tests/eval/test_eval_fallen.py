"""collect_fallen_states: real pushes in MuJoCo, kept where the scheduler starts a recovery."""

from __future__ import annotations

import numpy as np
import pytest

from switch_app.eval.fallen import FallenCollectCfg, collect_fallen_states
from switch_app.eval.runtime import Runtime
from switch_app.motion.builtin import builtin_library
from switch_app.reference.frame import yaw_of
from switch_app.sim.fallen import place_on


def test_pushed_robots_are_kept_at_rest_on_the_floor_next_to_their_reference():
    """No policy (PD on the reference + prior): a 500 N push fells it; it cannot get up."""
    rt = Runtime(builtin_library())
    try:
        cfg = FallenCollectCfg(count=2, per_episode=1, horizon_s=10.0, skills=("stand",))
        got = []
        states = collect_fallen_states(rt, cfg, progress=got.append)
    finally:
        rt.close()
    assert len(states) == 2 and sum(got) == 2 and states.meta["skills"] == {"stand": 2}
    assert np.all(states.qpos[:, 2] < 0.35)  # on the floor
    assert np.all(np.abs(states.qvel[:, 6:]).max(1) <= 0.5 + 1e-9)  # at rest (stationarity)
    # Relative to the recovery reference: the scheduler put its root on the robot's.
    assert np.all(np.linalg.norm(states.qpos[:, :2], axis=1) < 1e-6)
    q, _ = place_on(states.qpos[0], states.qvel[0], np.array([3.0, -1.0]), 0.5)
    assert q[:2] == pytest.approx([3.0, -1.0]) and q[2] == states.qpos[0, 2]
    assert np.isfinite(yaw_of(q[3:7]))


def test_a_library_without_the_skills_is_refused():
    rt = Runtime(builtin_library())
    try:
        with pytest.raises(ValueError, match="none of the skills"):
            collect_fallen_states(rt, FallenCollectCfg(count=1, skills=("moonwalk",)))
    finally:
        rt.close()
