"""``switch compare`` on real ``switch eval`` output: pairs, counts, re-run hints, errors."""

from __future__ import annotations

import json

import pytest
from conftest import TINY_EVAL_ARGS

from switch_app.cli.compare import CompareConfig, run_compare
from switch_app.cli.evaluate import run_eval
from switch_app.cli.main import parse


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    """A real eval (no policy, a trial per level, seed 2) and a copy with two outcomes flipped."""
    root = tmp_path_factory.mktemp("compare")
    a = root / "a" / "levels_s2"
    run_eval(parse(["eval", "--trials", "1", "--seed", "2", "--out", str(a), *TINY_EVAL_ARGS]))
    report = json.loads((a / "report.json").read_text())
    flipped = [report["trials"][0], report["trials"][2]]
    for trial in flipped:
        trial["success"] = not trial["success"]
    b = root / "b" / "levels_s2"
    b.mkdir(parents=True)
    (b / "report.json").write_text(json.dumps(report))
    return root, report, flipped


def test_compare_cli_counts_the_flipped_trials_and_prints_how_to_rerun_them(evaluated, capsys):
    root, report, flipped = evaluated
    cfg = parse(["compare", str(root / "a"), str(root / "b"), "--json"])
    assert isinstance(cfg, CompareConfig)
    out = run_compare(cfg)
    assert json.loads(capsys.readouterr().out) == json.loads(json.dumps(out))
    total = out["groups"][-1]
    assert (total["group"], total["trials"]) == ("all", 3)
    assert total["fixed"] + total["broken"] == 2
    assert total["fixed"] == sum(t["success"] for t in flipped)  # flipped to a pass = fixed
    ids = [f"{t['plan']['level']}:{t['plan']['index']}" for t in flipped]
    assert out["rerun"] == [f"--seed 2 --only {','.join(ids)}"]
    assert out["a"] == "A (none (PD+prior))"  # the same label on both sides is told apart

    run_compare(CompareConfig(a=root / "a", b=root / "b"))
    text = capsys.readouterr().out
    assert "McNemar p" in text and "| **all** | 3 |" in text
    assert "--seed 2 --only " + ",".join(ids) in text


def test_compare_cli_exits_with_the_file_for_a_missing_or_corrupt_report(evaluated, tmp_path):
    root, _, _ = evaluated
    with pytest.raises(SystemExit, match=r"switch compare: error: .*missing: no such file"):
        run_compare(CompareConfig(a=root / "a", b=tmp_path / "missing"))
    (tmp_path / "report.json").write_text("{")
    with pytest.raises(SystemExit, match=r"report.json: not a readable JSON eval report"):
        run_compare(CompareConfig(a=root / "a", b=tmp_path))
