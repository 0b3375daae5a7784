"""``switch eval``: skill-switching levels (Table I) and push recovery (Fig. 5) (layer: cli).

Examples::

    switch eval --policy policies/default/checkpoint.pt --trials 50 --out runs/eval
    switch eval --policy none --policy policies/default --levels easy,hard --trials 10
    switch eval --policy policies/default --push-force 25 --json          # perturbed levels
    switch eval --scenario push-recovery --policy policies/default --trials 10 --out runs/push

``--policy none`` (or no ``--policy``) runs without a network: zero residual, i.e. PD on the
reference joints plus the balance prior, so the scheduler and the metrics can be checked on
a fresh clone. Results are deterministic for a fixed ``--seed`` whatever ``--workers``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import tyro

from switch_app.eval.levels import (
    LEVELS,
    PushCfg,
    PushRecoveryCfg,
    TrialPlan,
    make_plans,
    make_push_recovery_plans,
    parse_levels,
    select_trials,
    trial_id,
)
from switch_app.eval.report import (
    estop_entry_lines,
    markdown_table,
    plot_errors_over_time,
    plot_levels,
    recovery_table,
    report_dict,
    summarise,
    summarise_recovery,
    write_json,
)
from switch_app.eval.runtime import policy_scheduler
from switch_app.eval.trials import PolicySpec, TrialCfg, TrialTask, run_tasks, with_series
from switch_app.graph.cache import load_or_build
from switch_app.graph.config import GraphCfg
from switch_app.graph.planners import commandable_skills
from switch_app.motion.library import MotionLibrary
from switch_app.motion.manifest import BUILTIN, load_library
from switch_app.policy.policy import Policy, PolicyError
from switch_app.scheduler.config import SchedulerCfg

NO_POLICY = "none"
NO_POLICY_LABEL = "none (PD+prior)"


@dataclass(frozen=True)
class EvalConfig:
    """Evaluate tracking policies on skill-switching levels or the push-recovery scenario."""

    policy: Annotated[tuple[str, ...], tyro.conf.UseAppendAction] = ()
    """Checkpoint file or run folder (its checkpoint.pt); repeat to compare; 'none' = no
    network (zero residual: PD + balance prior). Empty: 'none'."""
    motions: str | None = None
    """'builtin', 'builtin-roll' (with roll_over), a library folder or a library.toml file.
    None: the built-in library the policies were trained on ('builtin' for 'none')."""
    levels: str = "easy,medium,hard"
    """Comma-separated levels: easy = 1 skill switch, medium = 2, hard = 3."""
    trials: int = 50
    """Trials per level (paper: 50), or per mode in the push-recovery scenario."""
    push_force: float = 0.0
    """Random horizontal pushes of this force during level trials, N (paper: 25; 0: none)."""
    push_duration: float = 0.2
    """Duration of each random push, s."""
    push_interval: tuple[float, float] = (1.5, 3.0)
    """Range of the time between random pushes, s."""
    seed: int = 0
    """Seed of the trial plans (start states, targets, pushes)."""
    skills: str | None = None
    """Comma-separated skills to start on and command (None: every skill a command reaches
    from the scheduler's initial skill; on ``builtin-roll`` all but roll_over, which only a
    recovery enters)."""
    only: str | None = None
    """Comma-separated trials to run, as level:index (``medium:3,hard:41``; None: all): re-run
    the failed trials a run lists, same seed, same plans. Each result's ``paths`` in
    report.json (or ``--json``) gives every planned entry, hop and e-stop."""
    scenario: Literal["levels", "push-recovery"] = "levels"
    """``levels``: Table I; ``push-recovery``: Fig. 5, with and without scheduler recovery."""
    recovery_modes: tuple[Literal["scheduler", "none"], ...] = ("scheduler", "none")
    """Push-recovery modes to run: the scheduler's recovery, and none (the reference plays on);
    ``--recovery-modes scheduler`` halves the time when comparing policies."""
    workers: int = 2
    """Worker processes (one Runtime and one thread each)."""
    out: Path | None = None
    """Folder for table.md, report.json, config.json and plots (None: print only)."""
    json: bool = False
    """Print the JSON report instead of the markdown table."""
    trial: TrialCfg = field(default_factory=TrialCfg)
    """Trial timing and thresholds (settle, hold, timeout, failure threshold ...)."""
    recovery: PushRecoveryCfg = field(default_factory=PushRecoveryCfg)
    """Push-recovery scenario: skill, force, duration, push time."""
    graph: GraphCfg = field(default_factory=GraphCfg)
    """Skill graph the scheduler plans over: the hop costs (deployment-only, e.g.
    ``--graph.hop-height-weight 0`` to compare planners) and the edges (the policy was
    trained on the default's)."""
    scheduler: SchedulerCfg = field(default_factory=SchedulerCfg)
    """Online scheduler settings (e.g. ``--scheduler.drift-lag-s 2``); the push-recovery
    scenario's ``none`` mode turns its e-stop and drift replans off on top of these."""


def resolve_policy(text: str) -> PolicySpec:
    """Turn a --policy value into a PolicySpec ('none', a checkpoint or a run folder)."""
    if text.strip().lower() == NO_POLICY:
        return PolicySpec(NO_POLICY_LABEL, None)
    path = Path(text)
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.is_file():
        raise SystemExit(f"switch eval: error: no policy checkpoint at {path}")
    label = path.parent.name if path.name == "checkpoint.pt" else path.stem
    return PolicySpec(label, str(path))


def eval_motions(cfg: EvalConfig, specs: list[PolicySpec]) -> str:
    """Return --motions, or the one built-in library every policy given was trained on."""
    if cfg.motions is not None:
        return cfg.motions
    try:
        names = {Policy.load(Path(s.checkpoint)).trained_motions() for s in specs if s.checkpoint}
    except PolicyError as e:
        raise SystemExit(f"switch eval: error: {e}") from None
    if len(names) > 1:
        raise SystemExit(
            f"switch eval: error: the policies were trained on different libraries "
            f"{sorted(names)}; name one with --motions"
        )
    return names.pop() if names else BUILTIN


def resolve_policies(cfg: EvalConfig) -> list[PolicySpec]:
    """Return one PolicySpec per --policy (unique labels), 'none' when there is none."""
    specs = [resolve_policy(p) for p in (cfg.policy or (NO_POLICY,))]
    motions = eval_motions(cfg, specs)
    seen: dict[str, int] = {}
    out = []
    for s in specs:
        n = seen[s.label] = seen.get(s.label, 0) + 1
        label = s.label if n == 1 else f"{s.label}#{n}"
        out.append(dataclasses.replace(s, label=label, motions=motions))
    return out


def make_eval_plans(cfg: EvalConfig, skill_len: dict[str, int]) -> list[TrialPlan]:
    """Draw the trial plans of the run (levels or push recovery), then keep ``--only``'s."""
    plans = _draw_plans(cfg, skill_len)
    return plans if cfg.only is None else select_trials(plans, cfg.only)


def _draw_plans(cfg: EvalConfig, skill_len: dict[str, int]) -> list[TrialPlan]:
    if cfg.scenario == "push-recovery":
        if cfg.recovery.skill not in skill_len:
            raise SystemExit(f"switch eval: error: no skill {cfg.recovery.skill!r} in the motions")
        return make_push_recovery_plans(cfg.trials, cfg.seed, cfg.recovery)
    levels = parse_levels(cfg.levels)
    push = PushCfg(cfg.push_force, cfg.push_duration, cfg.push_interval)
    t = cfg.trial
    horizon = t.settle_s + max(LEVELS[lv] for lv in levels) * (t.max_timeout_s + t.hold_s)
    return make_plans(levels, cfg.trials, cfg.seed, skill_len, push, horizon)


def skill_lengths(
    cfg: EvalConfig, library: MotionLibrary, scheduler: SchedulerCfg | None = None
) -> dict[str, int]:
    """Frames per skill of the library, restricted to --skills.

    Without --skills, level trials keep to the skills a command reaches
    (``commandable_skills`` on the trials' graph from ``scheduler``'s initial skill): a trial
    commanding another one could only fail.
    """
    lengths = {c.name: c.num_frames for c in library.clips}
    if cfg.skills is None and cfg.scenario == "push-recovery":
        return lengths  # the push plans name one skill (--recovery.skill), checked by them
    if cfg.skills is None:
        scheduler = scheduler or cfg.scheduler
        graph, _, _ = load_or_build(library, cfg.graph)
        reach = commandable_skills(graph, scheduler.tau, scheduler.initial_skill)
        left = [n for n in lengths if n not in reach]
        if left:
            print(
                f"switch eval: no command reaches {left} (recoveries enter them by state): "
                "left out of the trials; --skills names the skills to run",
                file=sys.stderr,
            )
        return {n: k for n, k in lengths.items() if n in reach}
    names = [s.strip() for s in cfg.skills.split(",") if s.strip()]
    missing = [n for n in names if n not in lengths]
    if missing:
        raise SystemExit(f"switch eval: error: unknown skills {missing}; have {list(lengths)}")
    return {n: lengths[n] for n in names}


def make_tasks(cfg: EvalConfig, specs: list[PolicySpec], plans: list[TrialPlan]):
    """Every (policy, mode, plan) task; push recovery runs ``recovery_modes``."""
    modes = cfg.recovery_modes if cfg.scenario == "push-recovery" else ("scheduler",)
    if not modes:
        raise SystemExit("switch eval: error: --recovery-modes needs at least one mode")
    tasks = [
        TrialTask(s, p, cfg.trial, m, graph=cfg.graph, scheduler=cfg.scheduler)
        for s in specs
        for m in modes
        for p in plans
    ]
    return with_series(tasks, cfg.trial.series_trials)


def _progress(total: int):
    done = [0]

    def report(r) -> None:
        done[0] += 1
        ok = "ok" if r.success else "FAIL"
        print(
            f"[{done[0]}/{total}] {r.policy} {r.mode} {trial_id(r.plan)}: {ok}",
            file=sys.stderr,
        )

    return report


def write_outputs(out: Path, cfg: EvalConfig, rows, results, report: dict) -> None:
    """Write table.md, report.json, config.json and the plots into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    text = recovery_table(rows) if cfg.scenario == "push-recovery" else markdown_table(rows)
    (out / "table.md").write_text(text)
    write_json(out / "report.json", report)
    write_json(out / "config.json", json.loads(json.dumps(dataclasses.asdict(cfg), default=str)))
    if cfg.scenario == "levels":
        plot_levels(rows, out / "levels.png")
    plot_errors_over_time(results, out / "errors_over_time.png")


def run_eval(cfg: EvalConfig) -> dict:
    """Run the evaluation, print the table (or JSON), write --out; return the report dict."""
    specs = resolve_policies(cfg)
    library = load_library(specs[0].motions)
    try:  # what each policy's workers will run: the flags plus the policy's own settings
        runs = {s.label: _policy_scheduler(s, cfg.scheduler) for s in specs}
    except PolicyError as e:
        raise SystemExit(f"switch eval: error: {e}") from None
    try:
        for scheduler, _ in runs.values():  # here, not in each worker's traceback
            scheduler.check_skills(library.skill_names)
        scheduler = next(iter(runs.values()))[0]  # one plan set for all: side by side
        plans = make_eval_plans(cfg, skill_lengths(cfg, library, scheduler))
    except ValueError as e:
        raise SystemExit(f"switch eval: error: {e}") from None
    tasks = make_tasks(cfg, specs, plans)
    results = run_tasks(tasks, cfg.workers, progress=_progress(len(tasks)))
    rows = summarise_recovery(results) if cfg.scenario == "push-recovery" else summarise(results)
    meta = {
        "scenario": cfg.scenario,
        "seed": cfg.seed,
        "trials": cfg.trials,
        "levels": cfg.levels,
        "push_force": cfg.push_force,
        "motions": specs[0].motions,
        # Which frames the trials tracked: a re-authored built-in library keeps its name.
        "library_hash": library.content_hash(),
        "policies": [dataclasses.asdict(s) for s in specs],
        "graph": dataclasses.asdict(cfg.graph),
        "scheduler": dataclasses.asdict(cfg.scheduler),
        # The trial's horizons and thresholds: a push report's count depends on its horizon.
        "trial": dataclasses.asdict(cfg.trial),
        # Settings a policy carries, applied where the flags kept the default (per label).
        "policy_scheduler": {label: taken for label, (_, taken) in runs.items()},
    }
    report = report_dict(rows, results, meta)
    if cfg.out is not None:
        write_outputs(cfg.out, cfg, rows, results, report)
    if cfg.json:
        trials = [{k: v for k, v in t.items() if k != "series"} for t in report["trials"]]
        print(json.dumps({**report, "trials": trials}, indent=1))
    else:
        print(recovery_table(rows) if cfg.scenario == "push-recovery" else markdown_table(rows))
        if lines := estop_entry_lines(rows):
            print(lines)
        print(failed_line(results))
    return report


def _policy_scheduler(spec: PolicySpec, scheduler: SchedulerCfg) -> tuple[SchedulerCfg, dict]:
    if spec.checkpoint is None:
        return scheduler, {}
    return policy_scheduler(scheduler, Policy.load(Path(spec.checkpoint)))


def failed_line(results) -> str:
    """Return which trials failed, per policy and mode, as ``--only`` ids."""
    failed: dict[str, list[str]] = {}
    for r in results:
        who = r.policy if r.mode == "scheduler" else f"{r.policy} ({r.mode})"
        failed.setdefault(who, [])
        if not r.success:
            failed[who].append(trial_id(r.plan))
    parts = [f"{who}: {','.join(ids) or 'none'}" for who, ids in failed.items()]
    return "Failed trials (re-run with --only): " + ("; ".join(parts) or "none")


def main() -> None:
    """Parse ``switch eval`` arguments and run."""
    run_eval(tyro.cli(EvalConfig))


if __name__ == "__main__":
    main()
