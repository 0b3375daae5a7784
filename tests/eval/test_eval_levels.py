"""Level generator: counts, no repeats, start != first target, determinism, pushes."""

from __future__ import annotations

import numpy as np
import pytest

from switch_app.eval.levels import (
    LEVELS,
    PushCfg,
    PushRecoveryCfg,
    make_plans,
    make_push_recovery_plans,
    parse_levels,
    select_trials,
    trial_id,
)

SKILLS = {"stand": 201, "walk": 396, "kick": 289, "kungfu": 369}


def test_eval_levels_have_the_papers_switch_counts():
    assert LEVELS == {"easy": 1, "medium": 2, "hard": 3}
    plans = make_plans(("easy", "medium", "hard"), 20, 0, SKILLS)
    assert len(plans) == 60
    for p in plans:
        assert len(p.targets) == LEVELS[p.level]
        assert p.start_skill != p.targets[0]
        assert all(a != b for a, b in zip(p.targets, p.targets[1:], strict=False))
        assert 0 <= p.start_frame < SKILLS[p.start_skill]
        assert set(p.targets) <= set(SKILLS)
    assert [p.index for p in plans[:20]] == list(range(20))


def test_eval_plans_are_deterministic_and_seed_dependent():
    a = make_plans(("easy", "hard"), 10, 7, SKILLS, PushCfg(force=25.0))
    b = make_plans(("easy", "hard"), 10, 7, SKILLS, PushCfg(force=25.0))
    c = make_plans(("easy", "hard"), 10, 8, SKILLS, PushCfg(force=25.0))
    assert a == b
    assert a != c
    # a plan depends only on (seed, level, index): asking for fewer trials keeps the prefix
    assert make_plans(("hard",), 3, 7, SKILLS, PushCfg(force=25.0)) == a[10:13]


def test_eval_pushes_have_the_requested_force_and_spacing():
    plans = make_plans(("easy",), 5, 0, SKILLS, PushCfg(force=25.0), horizon=20.0)
    for p in plans:
        assert p.pushes
        ts = [e.t for e in p.pushes]
        assert ts[0] >= 1.0 and max(ts) < 20.0
        assert np.all(np.diff(ts) >= 1.5 - 1e-9)
        for e in p.pushes:
            assert np.hypot(*e.force[:2]) == pytest.approx(25.0) and e.force[2] == 0.0
    assert all(p.pushes == () for p in make_plans(("easy",), 5, 0, SKILLS))


def test_eval_push_recovery_plans_push_once_during_the_kick():
    plans = make_push_recovery_plans(4, 0, PushRecoveryCfg())
    assert len(plans) == 4
    for p in plans:
        assert p.start_skill == "kick" and p.targets == () and len(p.pushes) == 1
        assert np.hypot(*p.pushes[0].force[:2]) == pytest.approx(500.0)
        assert 0.8 <= p.pushes[0].t <= 1.6


def test_eval_parse_levels_rejects_unknown_names():
    assert parse_levels("easy, hard") == ("easy", "hard")
    with pytest.raises(ValueError, match="unknown levels"):
        parse_levels("easy,extreme")


def test_eval_select_trials_keeps_the_named_plans_of_the_full_draw():
    plans = make_plans(("easy", "hard"), 10, 7, SKILLS)
    picked = select_trials(plans, "hard:4, easy:2")
    assert [trial_id(p) for p in picked] == ["easy:2", "hard:4"]  # plan order, not text order
    assert picked == [plans[2], plans[14]]
    with pytest.raises(ValueError, match=r"--only: no trials \['hard:10'\].*level:index"):
        select_trials(plans, "easy:1,hard:10")
    with pytest.raises(ValueError, match="--only"):
        select_trials(plans, " , ")
