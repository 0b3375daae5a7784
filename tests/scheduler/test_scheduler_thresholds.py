"""The default A and B against the built-in library's distances (SchedulerCfg docstrings)."""

from __future__ import annotations

import numpy as np
from scheduler_helpers import Clock, builtin_setup, frame_state, last_frame, make_scheduler
from scipy.spatial.distance import cdist

from switch_app.scheduler import SchedulerCfg


def test_a_covers_two_steps_of_the_fastest_skill():
    graph, _, _ = builtin_setup()
    f, off = graph.features.astype(np.float64), graph.skill_offsets
    step = max(
        np.abs(np.diff(f[a:b], axis=0)).sum(1).max() for a, b in zip(off, off[1:], strict=False)
    )
    assert 2.0 * step < SchedulerCfg().A  # measured max 2.54


def test_b_separates_every_lying_frame_from_every_standing_frame():
    graph, table, _ = builtin_setup()
    h = table.root_pos_w[:, 2]
    f = graph.features.astype(np.float64)
    d = cdist(f[h < 0.2], f[h > 0.65], "cityblock")
    assert d.min() >= SchedulerCfg().B  # measured min 15.07


def test_a_lying_robot_never_enters_at_a_standing_frame():
    """Pins a bug found while writing the scheduler: with V* = 0 on T, J picked walk[0]
    (c = 22.8 < recovery_max_entry, 3 buffer steps) for a robot lying still 8.5 from the
    nearest lying frame; entries must pass the graph's root-height gate."""
    s = make_scheduler()
    c = Clock(s)
    c.run(2)
    s.command("walk")
    c.run(5)
    qpos, qvel = frame_state("lie_down", last_frame("lie_down"), still=True)
    qpos[7 + 15 :] += 0.5  # arms and wrists off: no frame within A, walk[0] at 22.8
    for _ in range(200):
        c.tick((qpos, qvel))
        if c.of("recovery_started"):
            break
    path = c.of("path_installed")[-1]
    assert path["trigger"] == "recovery" and path["entry_check"] == "plan"
    assert path["entry"]["skill"] in ("lie_down", "get_up")  # a lying frame, not walk[0]
    assert s.cfg.A < path["entry"]["distance"] < 10
    assert "get_up" in [seg[0] for seg in path["segments"]]


def test_init_is_not_blocked_by_the_stale_reset_frame():
    """Pins a bug: the first observe compared the new state with the reset frame and counted
    sim >= B as divergence instead of running the initialisation entry check."""
    s = make_scheduler()
    s.observe(*frame_state("dance", 120, xy=(2.0, 0.0)), 0.0)
    assert s.mode != "estop" and s.snapshot()["path"]["entry"]["distance"] < s.cfg.B
