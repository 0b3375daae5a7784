"""Paired trial-by-trial comparison of eval reports: counts, McNemar's p, refusals."""

from __future__ import annotations

import json

import pytest

from switch_app.eval.compare import (
    ReportError,
    compare,
    comparison_table,
    load_outcomes,
    mcnemar_p,
    rerun_hints,
)


def _trial(level, index, success, start=("walk", 10), policy="p", mode="scheduler"):
    plan = {"level": level, "index": index, "start_skill": start[0], "start_frame": start[1]}
    plan |= {"targets": ["stand"], "pushes": []}
    return {"policy": policy, "mode": mode, "success": success, "plan": plan}


def _write(path, seed, trials, scenario="levels"):
    path.mkdir(parents=True, exist_ok=True)
    report = {"meta": {"scenario": scenario, "seed": seed}, "rows": [], "trials": trials}
    (path / "report.json").write_text(json.dumps(report))
    return path


def test_mcnemar_p_is_the_two_sided_exact_binomial():
    assert mcnemar_p(0, 0) == 1.0
    assert mcnemar_p(0, 6) == pytest.approx(2 * 0.5**6)  # one-sided 1/64, doubled
    assert mcnemar_p(1, 5) == pytest.approx(2 * 7 / 64)  # P(X <= 1), X ~ Bin(6, 1/2)
    assert mcnemar_p(5, 1) == mcnemar_p(1, 5)
    assert mcnemar_p(16, 18) > 0.8  # session 33's v78 against v77: no evidence


def test_compare_counts_fixed_and_broken_trials_per_level_and_start_skill(tmp_path):
    a_trials = [_trial("easy", 0, True), _trial("easy", 1, False, ("dance", 150))]
    a_trials += [_trial("hard", 0, True, ("kick", 130)), _trial("hard", 1, False)]
    b_trials = [_trial("easy", 0, True), _trial("easy", 1, True, ("dance", 150))]
    b_trials += [_trial("hard", 0, False, ("kick", 130)), _trial("hard", 1, False)]
    a = load_outcomes(_write(tmp_path / "a" / "s3", 3, a_trials).parent)
    b = load_outcomes(_write(tmp_path / "b", 3, b_trials) / "report.json")
    c = compare(a, b, "old", "new")
    rows = {g.group: (g.trials, g.a_passed, g.b_passed, g.fixed, g.broken) for g in c.groups}
    assert rows == {"easy": (2, 1, 2, 1, 0), "hard": (2, 1, 0, 0, 1), "all": (4, 2, 2, 1, 1)}
    assert [g.group for g in c.groups] == ["easy", "hard", "all"]
    assert c.by_start_skill == {"dance": (1, 0), "kick": (0, 1)}
    assert [(d.level, d.index, d.start, d.fixed) for d in c.discordant] == [
        ("easy", 1, "dance@150", True),
        ("hard", 0, "kick@130", False),
    ]
    assert rerun_hints(c) == ["--seed 3 --only easy:1,hard:0"]
    table = comparison_table(c)
    assert "| **all** | 4 | 2 | 2 | 1 | 1 | 1.000 |" in table and "| kick | 0 | 1 |" in table


def test_compare_pairs_by_seed_and_leaves_unpaired_trials_out(tmp_path):
    _write(tmp_path / "a" / "s0", 0, [_trial("easy", 0, False)])
    _write(tmp_path / "a" / "s1", 1, [_trial("easy", 0, True)])
    _write(tmp_path / "b" / "s1", 1, [_trial("easy", 0, False)])
    c = compare(load_outcomes(tmp_path / "a"), load_outcomes(tmp_path / "b"))
    assert c.seeds == [1] and c.unpaired == (1, 0)
    assert (c.groups[-1].fixed, c.groups[-1].broken) == (0, 1)
    with pytest.raises(ReportError, match="no trial of A pairs"):
        compare(load_outcomes(tmp_path / "a" / "s0"), load_outcomes(tmp_path / "b"))


def test_compare_refuses_trials_whose_plans_differ(tmp_path):
    a = load_outcomes(_write(tmp_path / "a", 0, [_trial("easy", 0, True, ("walk", 10))]))
    b = load_outcomes(_write(tmp_path / "b", 0, [_trial("easy", 0, True, ("walk", 11))]))
    with pytest.raises(ReportError, match=r"seed 0 easy:0 has different plans.*walk@10"):
        compare(a, b)


def test_a_report_with_several_policies_needs_one_named(tmp_path):
    two = [_trial("easy", 0, True, policy="x"), _trial("easy", 0, False, policy="y")]
    d = _write(tmp_path, 0, two)
    with pytest.raises(ReportError, match=r"holds policies \['x', 'y'\]"):
        load_outcomes(d)
    assert [o.success for o in load_outcomes(d, "y").values()] == [False]
    with pytest.raises(ReportError, match="no trials of policy 'z'"):
        load_outcomes(d, "z")


def test_the_same_seed_twice_is_refused(tmp_path):
    _write(tmp_path / "r1", 5, [_trial("easy", 0, True)])
    _write(tmp_path / "r2", 5, [_trial("easy", 0, True)])
    with pytest.raises(ReportError, match="r2/report.json: trial seed 5 easy:0 is also in"):
        load_outcomes(tmp_path)


def test_bad_reports_are_named_with_the_field(tmp_path):
    with pytest.raises(ReportError, match="no report.json under it"):
        load_outcomes(tmp_path)
    with pytest.raises(ReportError, match="no such file or folder"):
        load_outcomes(tmp_path / "missing")
    bad = tmp_path / "report.json"
    bad.write_text('{"meta": {"seed": 0')
    with pytest.raises(ReportError, match=r"report.json: not a readable JSON eval report"):
        load_outcomes(bad)
    bad.write_text(json.dumps({"meta": {"seed": 0, "scenario": "levels"}}))
    with pytest.raises(ReportError, match="field 'trials' missing"):
        load_outcomes(bad)
    trial = _trial("easy", 0, "yes")
    _write(tmp_path, 0, [trial])
    with pytest.raises(ReportError, match=r"trials\[0\].success: expected true or false"):
        load_outcomes(bad)
    del trial["plan"]["start_frame"]
    trial["success"] = True
    _write(tmp_path, 0, [trial])
    with pytest.raises(ReportError, match=r"trials\[0\].plan: field 'start_frame' missing"):
        load_outcomes(bad)
