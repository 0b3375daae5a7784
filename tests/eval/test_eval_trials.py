"""Trial runner on the real Runtime (no policy), determinism, and the ``switch eval`` CLI."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from conftest import TINY_EVAL_ARGS

from switch_app.cli.evaluate import (
    EvalConfig,
    failed_line,
    make_tasks,
    resolve_policies,
    run_eval,
)
from switch_app.cli.main import parse
from switch_app.eval.levels import PushEvent, TrialPlan, make_plans
from switch_app.eval.trials import (
    PolicySpec,
    TrialCfg,
    TrialTask,
    _deadline,
    get_runtime,
    path_summary,
    run_task,
    run_tasks,
)
from switch_app.motion.builtin import builtin_library

TINY = TrialCfg(settle_s=0.1, hold_s=0.2, timeout_s=0.6, max_timeout_s=0.6, series_trials=1)
NONE = PolicySpec("none", None)


@pytest.fixture(scope="module")
def runtime():
    return get_runtime(NONE, "scheduler")


def test_eval_start_at_puts_robot_and_reference_on_the_frame(runtime):
    snap = runtime.start_at("kick", 50)
    table = runtime.table
    assert snap["t"] == 0.0 and snap["ref_skill"] == "kick"
    assert snap["ref_frame"] == table.frame_id(table.library.skill_names.index("kick"), 50)
    np.testing.assert_allclose(snap["qpos"], snap["ref_qpos"], atol=1e-5)
    assert snap["scheduler"]["commanded_skill"] == "kick"
    runtime.tick()
    assert runtime.snapshot()["ref_frame"] == snap["ref_frame"] + 1  # plays on, no replanning


def test_eval_same_plan_gives_the_same_result_whatever_ran_before(runtime):
    plan = TrialPlan("easy", 0, "stand", 20, ("walk",), (PushEvent(0.2, (25.0, 0, 0), 0.1),))
    other = TrialPlan("easy", 1, "dance", 100, ("kick",))
    a = run_task(TrialTask(NONE, plan, TINY))
    run_task(TrialTask(NONE, other, TINY))
    b = run_task(TrialTask(NONE, plan, TINY))
    assert a.sums == b.sums and a.marks == b.marks and a.reached == b.reached
    assert a.sums["nr"][1] == round(a.duration / 0.02) > 0
    assert any(kind == "push" for _, kind, _ in a.marks)


def test_eval_one_trial_run_without_policy_is_deterministic_for_a_seed():
    lengths = {"stand": 201, "walk": 396, "kick": 289}
    plans = make_plans(("medium",), 1, 3, lengths)
    assert plans == make_plans(("medium",), 1, 3, lengths)
    a = run_tasks([TrialTask(NONE, plans[0], TINY)], workers=1)[0]
    b = run_tasks([TrialTask(NONE, plans[0], TINY)], workers=1)[0]
    assert a.to_dict() == b.to_dict()


def test_eval_cli_smoke_one_trial_per_level(tmp_path, capsys):
    cfg = parse(["eval", "--trials", "1", "--out", str(tmp_path), "--json", *TINY_EVAL_ARGS])
    assert isinstance(cfg, EvalConfig) and cfg.policy == ()
    report = run_eval(cfg)
    printed = json.loads(capsys.readouterr().out)
    assert [r["level"] for r in printed["rows"]] == ["easy", "medium", "hard"]
    assert printed["rows"][0]["policy"] == "none (PD+prior)"
    for name in ("table.md", "report.json", "config.json", "levels.png", "errors_over_time.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert "***Hard***" in (tmp_path / "table.md").read_text()
    assert len(report["trials"]) == 3
    assert [len(t["plan"]["targets"]) for t in report["trials"]] == [1, 2, 3]


def test_eval_cli_push_recovery_runs_both_modes(tmp_path, capsys):
    args = ["eval", "--scenario", "push-recovery", "--trials", "1", "--policy", "none"]
    args += ["--trial.recovery-horizon-s", "0.4", "--recovery.at", "0.1", "0.2", *TINY_EVAL_ARGS]
    report = run_eval(parse([*args, "--out", str(tmp_path)]))
    assert [r["mode"] for r in report["rows"]] == ["scheduler", "none"]
    assert report["meta"]["trial"]["recovery_horizon_s"] == 0.4  # a count's horizon is kept
    assert "| recovery |" in capsys.readouterr().out
    assert (tmp_path / "table.md").exists()
    report = run_eval(parse([*args, "--recovery-modes", "scheduler"]))
    assert [r["mode"] for r in report["rows"]] == ["scheduler"]
    with pytest.raises(SystemExit, match="at least one mode"):
        run_eval(parse([*args, "--recovery-modes"]))


def test_eval_policy_arguments(tmp_path):
    assert parse(["eval", "--policy", "none", "--policy", "none"]).policy == ("none", "none")
    labels = [s.label for s in resolve_policies(EvalConfig(policy=("none", "none")))]
    assert labels == ["none (PD+prior)", "none (PD+prior)#2"]
    with pytest.raises(SystemExit, match="no policy checkpoint"):
        resolve_policies(EvalConfig(policy=(str(tmp_path / "missing.pt"),)))


def test_eval_runs_policies_on_the_built_in_library_they_were_trained_on(tmp_path):
    import torch

    default = "policies/default/checkpoint.pt"
    ckpt = torch.load(default, weights_only=True)
    ckpt["metadata"]["library_name"] = "builtin"  # the shipped v66 is builtin-roll's
    torch.save(ckpt, tmp_path / "seven.pt")
    assert {s.motions for s in resolve_policies(EvalConfig(policy=(default, "none")))} == {
        "builtin-roll"
    }
    seven = resolve_policies(EvalConfig(policy=(str(tmp_path / "seven.pt"),)))
    assert seven[0].motions == "builtin"
    named = EvalConfig(policy=(str(tmp_path / "seven.pt"),), motions="builtin-roll")
    assert resolve_policies(named)[0].motions == "builtin-roll"  # --motions wins
    with pytest.raises(SystemExit, match="different libraries.*--motions"):
        resolve_policies(EvalConfig(policy=(default, str(tmp_path / "seven.pt"))))


def test_eval_recorded_metrics_match_the_envs_own_errors(runtime):
    from switch_app.eval import metrics
    from switch_app.eval.trials import Recorder

    runtime.start_at("walk", 0)
    rec = Recorder()
    for _ in range(40):
        rec.add(runtime, runtime.tick())
    errs = metrics.per_frame_errors(rec.trace())
    for name in ("mpbpe", "g_mpbpe"):
        np.testing.assert_allclose(errs[name], rec.array(name), rtol=1e-5, atol=1e-6)


def test_a_command_whose_planned_path_needs_longer_gets_that_long():
    """Standing -> get_up lies down first (14 s): a fixed 10 s deadline missed it always."""
    cfg = TrialCfg(timeout_s=10.0, reach_slack_s=3.0, max_timeout_s=40.0)
    plan = {"type": "path_installed", "trigger": "command", "t": 5.02, "reach_steps": 700}
    assert _deadline([plan], 5.0, 15.0, 0.02, cfg) == pytest.approx(5.0 + 0.02 + 14.0 + 3.0)
    short = {**plan, "reach_steps": 50}
    assert _deadline([short], 5.0, 15.0, 0.02, cfg) == 15.0  # timeout_s is the least
    unreached = {**plan, "reach_steps": -1}
    drift = {**plan, "trigger": "drift"}
    assert _deadline([unreached, drift], 5.0, 15.0, 0.02, cfg) == 15.0
    far = {**plan, "reach_steps": 5000}
    assert _deadline([far], 5.0, 15.0, 0.02, cfg) == 45.0  # capped by max_timeout_s


def _first_hop_height_gap(rt, skill: str, frame: int, target: str) -> float:
    """Root-height gap (m) of the first hop the scheduler plans from skill[frame] to target."""
    from switch_app.scheduler.intents import RequestSkill

    rt.start_at(skill, frame)
    rt.submit(RequestSkill(target))
    rt.tick()
    hops = rt.snapshot()["scheduler"]["path"]["transitions"]
    assert hops, f"{skill}[{frame}] -> {target}: no hop planned"
    return hops[0]["height_gap"]


def test_eval_graph_options_reach_the_scheduler(runtime):
    """--graph.* sets the graph the trials' scheduler plans over: without the height cost the
    plan from kungfu's horse stance to get_up hops across more than 15 cm of root height;
    with the default it bridges at most 5 cm (tests/graph pins both)."""
    cfg = parse(["eval", "--graph.hop-height-weight", "0", *TINY_EVAL_ARGS])
    assert cfg.graph.hop_height_weight == 0.0
    plan = TrialPlan("easy", 0, "kungfu", 210, ("get_up",))
    tasks = make_tasks(cfg, [NONE], [plan])
    assert [t.graph for t in tasks] == [cfg.graph]
    free = get_runtime(NONE, "scheduler", cfg.graph)
    assert free is not runtime and free.graph.cfg.hop_height_weight == 0.0
    assert _first_hop_height_gap(free, "kungfu", 210, "get_up") > 0.15
    assert _first_hop_height_gap(runtime, "kungfu", 210, "get_up") <= 0.05 + 1e-6
    report = run_eval(dataclasses.replace(cfg, trials=1, levels="easy", json=True))
    assert report["meta"]["graph"]["hop_height_weight"] == 0.0
    # The library's hash tells a re-authored built-in library from the shipped one.
    assert report["meta"]["library_hash"] == builtin_library().content_hash()
    assert list(report["meta"]["policy_scheduler"].values()) == [{}]  # no policy, no settings


def test_eval_scheduler_options_reach_the_trials_runtime():
    """--scheduler.* sets the trials' scheduler; mode none turns its recovery off on top."""
    from switch_app.eval.trials import NO_RECOVERY_B, runtime_cfg

    cfg = parse(["eval", "--scheduler.drift-lag-s", "2", "--scheduler.A", "5", *TINY_EVAL_ARGS])
    assert (cfg.scheduler.drift_lag_s, cfg.scheduler.A) == (2.0, 5.0)
    plan = TrialPlan("easy", 0, "stand", 0, ("walk",))
    (task,) = make_tasks(cfg, [NONE], [plan])
    assert task.scheduler == cfg.scheduler
    rt = get_runtime(NONE, "scheduler", task.graph, task.scheduler)
    assert rt.scheduler.cfg.drift_lag_s == 2.0 and rt.scheduler.cfg.A == 5.0
    off = runtime_cfg("none", task.graph, task.scheduler).scheduler
    assert (off.B, off.drift_replan, off.drift_lag_s) == (NO_RECOVERY_B, False, 2.0)


def test_eval_only_reruns_the_named_trials_and_logs_their_paths(capsys):
    cfg = parse(["eval", "--trials", "3", "--levels", "easy,medium", *TINY_EVAL_ARGS])
    full = run_eval(cfg)
    printed = capsys.readouterr().out
    assert printed.rstrip().splitlines()[-1] == failed_line_of(full["trials"])
    again = run_eval(dataclasses.replace(cfg, only="medium:2"))
    (trial,) = again["trials"]
    assert trial == full["trials"][5]  # the same trial as in the full run
    starts = [p for p in trial["paths"] if p[1] == "command"]
    assert len(starts) == 2  # one planned path per command, each read as entry > segments
    target = trial["plan"]["targets"][0]
    assert any(f"> {target} " in s or s.endswith(f"> {target}") for _, _, s in trial["paths"])
    with pytest.raises(SystemExit, match="--only"):
        run_eval(dataclasses.replace(cfg, only="hard:0"))


def failed_line_of(trials: list[dict]) -> str:
    ids = [f"{t['plan']['level']}:{t['plan']['index']}" for t in trials if not t["success"]]
    return f"Failed trials (re-run with --only): none (PD+prior): {','.join(ids) or 'none'}"


def test_path_summary_reads_entry_then_segments():
    event = {
        "entry_check": "plan",
        "entry": {"skill": "lie_down", "frame": 223, "distance": 7.94, "buffers": 0},
        "segments": [("lie_down", 223, 225), ("get_up", 493, 735), ("walk", 0, 0)],
    }
    expected = "plan lie_down 223 (d 7.9) > lie_down 223-225 > get_up 493-735 > walk 0"
    assert path_summary(event) == expected
    assert failed_line([]) == "Failed trials (re-run with --only): none"


def test_eval_checks_a_policys_own_settings_before_it_runs(tmp_path):
    """The skill names the workers would run with include the policy's recorded settings."""
    import shutil

    from switch_app import paths
    from switch_app.policy import set_scheduler_settings

    ckpt = tmp_path / "checkpoint.pt"
    shutil.copy(paths.POLICIES_DIR / "default" / "checkpoint.pt", ckpt)
    set_scheduler_settings(ckpt, {"recovery_B": 24.0, "recovery_B_skills": ["rol_over"]})
    cfg = parse(["eval", "--policy", str(ckpt)])
    with pytest.raises(SystemExit, match=r"recovery_B_skills: unknown skills \['rol_over'\]"):
        run_eval(cfg)


def test_eval_names_an_unknown_recovery_b_skill_before_it_runs():
    cfg = parse(["eval", "--policy", "none", "--scheduler.recovery-B-skills", "rol_over"])
    with pytest.raises(
        SystemExit, match=r"error: scheduler.recovery_B_skills: unknown skills \['rol_over'\]"
    ):
        run_eval(cfg)


def test_eval_plans_only_the_skills_a_command_reaches(capsys):
    """On builtin-roll no path reaches roll_over (it starts face down): without --skills the
    trials leave it out and say so; named, it is run. builtin's seven are all reachable."""
    from switch_app.cli.evaluate import skill_lengths
    from switch_app.motion.manifest import load_library

    roll = load_library("builtin-roll")
    lengths = skill_lengths(parse(["eval", "--motions", "builtin-roll"]), roll)
    assert list(lengths) == [n for n in roll.skill_names if n != "roll_over"]
    assert "no command reaches ['roll_over']" in capsys.readouterr().err
    push = parse(["eval", "--motions", "builtin-roll", "--scenario", "push-recovery"])
    assert list(skill_lengths(push, roll)) == list(roll.skill_names)  # plans name kick only
    named = skill_lengths(parse(["eval", "--skills", "roll_over,stand"]), roll)
    assert list(named) == ["roll_over", "stand"]
    seven = builtin_library()
    assert list(skill_lengths(parse(["eval"]), seven)) == list(seven.skill_names)
    assert capsys.readouterr().err == ""


def test_eval_trial_counts_the_reference_swings_it_plays(runtime):
    from switch_app.eval.trials import Recorder, _swings

    table = runtime.table
    walk = table.library.clips[table.library.skill_names.index("walk")]
    lift = int(np.flatnonzero(~walk.contact.all(axis=1))[0])  # walk's first swing
    runtime.start_at("walk", lift - 10)
    rec, frames = Recorder(), []
    for _ in range(60):  # without a policy the robot drifts: replans, then an e-stop
        snap = runtime.tick()
        rec.add(runtime, snap)
        frames.append(snap["ref_frame"])
    ref_air = rec.array("ref_foot_air")
    np.testing.assert_array_equal(ref_air, ~table.contact[frames].astype(bool))
    counted = _swings(rec, None, raised=0.3)
    assert set(counted) == {"walk"}
    air, n = counted["walk"]
    tracked = ~rec.array("damping")  # damped, the robot is not asked to lift its foot
    assert rec.array("damping").any() and n == (ref_air & tracked[:, None]).sum() > 0
    assert air == (ref_air & rec.array("robot_foot_air") & tracked[:, None]).sum()
    assert _swings(rec, 5, raised=0.3) == {}  # failed before the swing began
    # Each e-stop is filed under the entry of the path installed last before it.
    last, expected = None, []
    for t, kind, text in rec.paths:
        if kind == "estop":
            expected.append((t, *((last[1], int(last[2])) if last else (None, None))))
        else:
            last = text.split()[:3]  # check, skill, frame
    assert expected and rec.estop_entries == expected
