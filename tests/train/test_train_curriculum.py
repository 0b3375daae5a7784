"""Curriculum schedules: hand-computed values at progress 0, 0.5 and 1."""

from __future__ import annotations

import pytest

from switch_app.train.curriculum import (
    CurriculumCfg,
    aug_prob,
    curriculum_values,
    penalty_scale,
    ramp_fraction,
    termination_threshold,
)


def test_full_window_ramps_linearly():
    cfg = CurriculumCfg(ramp=(0.0, 1.0))
    # aug: 0.1 -> 0.5; at 0.5: 0.1 + 0.4 * 0.5 = 0.3
    assert [aug_prob(cfg, p) for p in (0, 0.5, 1)] == pytest.approx([0.1, 0.3, 0.5])
    # penalty: 0.1 -> 1.0; at 0.5: 0.1 + 0.9 * 0.5 = 0.55
    assert [penalty_scale(cfg, p) for p in (0, 0.5, 1)] == pytest.approx([0.1, 0.55, 1.0])
    # termination: 0.8 -> 0.3 m; at 0.5: 0.8 - 0.5 * 0.5 = 0.55
    assert [termination_threshold(cfg, p) for p in (0, 0.5, 1)] == pytest.approx([0.8, 0.55, 0.3])


def test_default_window_holds_final_values_after_80_percent():
    cfg = CurriculumCfg()  # ramp (0, 0.8): progress 0.5 is 0.625 of the way
    assert aug_prob(cfg, 0.5) == pytest.approx(0.1 + 0.4 * 0.625)  # 0.35
    assert penalty_scale(cfg, 0.5) == pytest.approx(0.1 + 0.9 * 0.625)  # 0.6625
    assert termination_threshold(cfg, 0.5) == pytest.approx(0.8 - 0.5 * 0.625)  # 0.4875
    assert termination_threshold(cfg, 0.9) == pytest.approx(0.3)
    assert ramp_fraction(-1.0, (0.2, 0.4)) == 0.0 and ramp_fraction(
        0.3, (0.2, 0.4)
    ) == pytest.approx(0.5)


def test_disabled_curricula_sit_at_final_values_and_base_never_augments():
    cfg = CurriculumCfg()
    assert curriculum_values(cfg, 0.0, enabled=False) == pytest.approx(
        {"aug_prob": 0.5, "penalty_scale": 1.0, "termination_threshold": 0.3}
    )
    assert curriculum_values(cfg, 0.0, enabled=True, augment=False)["aug_prob"] == 0.0
