"""Table rows, markdown layout, JSON and plots from hand-built trial results."""

from __future__ import annotations

import json

import numpy as np
import pytest

from switch_app.eval.levels import PushEvent, TrialPlan
from switch_app.eval.report import (
    estop_entry_lines,
    estops_by_entry,
    markdown_table,
    plot_errors_over_time,
    plot_levels,
    recovery_table,
    report_dict,
    success_interval,
    summarise,
    summarise_recovery,
    write_json,
)
from switch_app.eval.trials import TrialResult, landing

KEYS = ("nr", "g_mpbpe", "mpbpe", "mpjpe", "mpjve", "mpbve", "mpbae")


def _result(
    policy,
    level,
    index,
    success,
    err,
    frames=10,
    mode="scheduler",
    resume=None,
    landed=None,
    swings=None,
    estop_entries=(),
):
    plan = TrialPlan(level, index, "stand", 3, ("walk",) * {"easy": 1, "hard": 3}.get(level, 0))
    n = len(plan.targets)
    return TrialResult(
        policy=policy,
        mode=mode,
        plan=plan,
        success=success,
        failed_at=None if success else 1.0,
        reached=(success,) * n,
        time_to_reach=(1.5 if success else None,) * n,
        sums={k: (err * frames, frames) for k in KEYS},
        falls=0 if success else 1,
        estops=len(estop_entries),
        recoveries=0,
        recovery_times=(),
        resume_time=resume,
        landed=landed,
        stood_up=resume is not None,
        duration=3.0,
        marks=[(0.5, "command", "walk"), (2.0, "reached", "walk")],
        series={"t": [0.02, 0.04], "mpbpe": [0.1, 0.2], "g_mpbpe": [0.1, 0.3]},
        swings=swings or {},
        estop_entries=list(estop_entries),
    )


def _results():
    return [
        _result("a", "easy", 0, True, 0.1, frames=10),
        _result("a", "easy", 1, False, 0.4, frames=30),
        _result("b", "easy", 0, True, 0.05),
        _result("a", "hard", 0, True, 0.2),
        _result("b", "hard", 0, True, 0.3),
    ]


def test_eval_summary_pools_frames_and_counts_successes():
    rows = summarise(_results())
    assert [(r.policy, r.level) for r in rows] == [
        ("a", "easy"),
        ("b", "easy"),
        ("a", "hard"),
        ("b", "hard"),
    ]
    a = rows[0]
    assert a.trials == 2 and a.ssr == 50.0 and a.switch_rate == 50.0
    # frame-weighted: (0.1 * 10 + 0.4 * 30) / 40 = 0.325
    assert a.mpbpe == pytest.approx(0.325)
    assert a.time_to_reach == pytest.approx(1.5) and a.falls == 1 and a.frames == 40
    assert a.falls_per_min == pytest.approx(60.0 * 1 / (2 * 3.0))  # 1 fall in 6 s


def test_eval_swing_air_pools_frames_per_skill_and_shows_in_the_table():
    rs = [
        _result("a", "easy", 0, True, 0.1, swings={"walk": (10, 40), "kick": (0, 30)}),
        _result("a", "easy", 1, True, 0.1, swings={"walk": (30, 40)}),
        _result("a", "hard", 0, True, 0.1),  # no swing reached: no figure, not 0 %
    ]
    easy, hard = summarise(rs)
    assert easy.swing_air == pytest.approx(100 * 40 / 110)
    assert easy.swing_air_by_skill == pytest.approx({"walk": 50.0, "kick": 0.0})
    assert np.isnan(hard.swing_air) and hard.swing_air_by_skill == {}
    line = next(ln for ln in markdown_table([easy, hard]).splitlines() if "(n=2)" in ln)
    assert line.endswith("| 36.36 | walk 50 (80), kick 0 (30) |")


def test_eval_markdown_table_has_the_paper_layout():
    text = markdown_table(summarise(_results()))
    lines = text.strip().splitlines()
    assert lines[0].startswith("| Method | SSR (%) ↑ | NR ↑ | E_g-mpbpe (m) ↓ | E_mpbpe (m) ↓")
    assert "| ***Easy*** |" in text and "| ***Hard*** |" in text
    assert text.index("***Easy***") < text.index("***Hard***")
    easy_b = next(line for line in lines if line.startswith("| b (n=1)"))
    assert "**100.00**" in easy_b and "**0.050**" in easy_b  # best SSR and lowest error bold
    assert all(line.count("|") == lines[0].count("|") for line in lines)


def _wilson(k, n, z=1.959964):
    p = k / n
    mid = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return 100 * (mid - half), 100 * (mid + half)


@pytest.mark.parametrize(("k", "n"), [(49, 50), (45, 50), (0, 20), (50, 50), (18, 30)])
def test_eval_success_interval_is_wilsons(k, n):
    lo, hi = success_interval(k, n)
    assert (lo, hi) == pytest.approx(_wilson(k, n), abs=1e-3)
    assert lo <= 100 * k / n <= hi


def test_eval_success_interval_narrows_with_trials_and_shows_in_the_table():
    assert np.diff(success_interval(45, 50)) > np.diff(success_interval(450, 500))
    rows = summarise(_results())
    assert rows[0].ssr_ci == pytest.approx(_wilson(1, 2), abs=1e-3)
    easy_a = next(ln for ln in markdown_table(rows).splitlines() if ln.startswith("| a (n=2)"))
    lo, hi = _wilson(1, 2)
    assert f"| {lo:.0f}–{hi:.0f} |" in easy_a
    assert all(np.isnan(success_interval(0, 0)))


def test_eval_json_and_plots_are_written(tmp_path):
    results = _results()
    rows = summarise(results)
    report = report_dict(rows, results, {"seed": 0})
    path = write_json(tmp_path / "r.json", report)
    back = json.loads(path.read_text())
    assert back["rows"][0]["ssr"] == 50.0 and len(back["trials"]) == 5
    assert back["trials"][1]["time_to_reach"] == [None]
    assert plot_levels(rows, tmp_path / "levels.png").stat().st_size > 0
    assert plot_errors_over_time(results, tmp_path / "err.png").stat().st_size > 0


def test_eval_recovery_summary_rates_and_times():
    push = (PushEvent(1.0, (500.0, 0.0, 0.0), 0.2),)
    rs = [
        _result("a", "push-recovery", 0, True, 0.1, resume=4.0, landed="back"),
        _result("a", "push-recovery", 1, True, 0.1, resume=6.0, landed="side"),
        _result("a", "push-recovery", 0, False, 0.1, mode="none", landed="front"),
    ]
    for r in rs:
        r.plan = TrialPlan("push-recovery", r.plan.index, "kick", 0, (), push)
    rows = summarise_recovery(rs)
    assert [(r.mode, r.recovery_rate) for r in rows] == [("scheduler", 100.0), ("none", 0.0)]
    assert rows[0].time_to_resume == pytest.approx(5.0)
    assert (rows[0].on_back, rows[0].stood_up, rows[1].on_back) == (50.0, 100.0, 0.0)
    table = recovery_table(rows)
    assert "| a (n=2) | scheduler | 0.0 | 50.0 | 100.0 | 100.0 | 34–100 | 5.00 |" in table
    assert rows[0].by_landing == {"back": (1, 1), "side": (1, 1)}
    assert rows[1].by_landing == {"front": (0, 1)}
    assert "| back 1/1, side 1/1 |" in recovery_table(rows)


@pytest.mark.parametrize(
    ("pitch", "expected"), [(-np.pi / 2, "back"), (np.pi / 2, "front"), (0.0, "side")]
)
def test_eval_landing_reads_which_way_the_pelvis_faces(pitch, expected):
    """Lying on the back the pelvis' forward axis points up (a -90 deg pitch)."""
    quat = np.array([np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0])
    assert landing(quat) == expected
    roll = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])  # on its left side
    assert landing(roll) == "side"


def test_estops_are_counted_by_the_entry_before_them():
    entries = [(1.0, "get_up", 102), (5.0, "get_up", 126), (9.0, "kick", 110)]
    results = [
        _result("a", "push", 0, False, 0.2, mode="scheduler", estop_entries=entries),
        _result("a", "push", 1, False, 0.2, estop_entries=[(0.1, None, None)]),
        _result("a", "push", 2, True, 0.2, resume=9.0, estop_entries=[(2.0, "get_up", 560)]),
    ]
    got = estops_by_entry(results)
    assert list(got) == ["get_up", "-", "kick"]  # most e-stops first, ties by name
    assert got["get_up"] == {"estops": 3, "frames": {"100-149": 2, "550-599": 1}}
    assert got["-"] == {"estops": 1, "frames": {"-": 1}}
    (row,) = summarise_recovery(results)
    assert row.estops == 5 and row.estops_by_entry == got
    line = estop_entry_lines([row])
    assert line == (
        "a (scheduler): e-stops after entries in get_up 3 (100-149: 2, 550-599: 1), "
        "- 1 (-: 1), kick 1 (100-149: 1)"
    )
    levels = summarise(_results())
    assert all(r.estops_by_entry == {} for r in levels) and estop_entry_lines(levels) == ""
    assert json.loads(json.dumps(report_dict([row], results, {})))["rows"][0]["estops_by_entry"]
