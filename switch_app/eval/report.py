"""Aggregate trial results into Table I rows, markdown, JSON and plots (layer: eval).

Rows are (policy, level); SSR is the share of trials that reached every commanded target
without failing, NR and the errors are pooled over all imitation frames of the level
(``metrics.pooled_means``: NR = 1/T sum_t r_bar_t with T the frames processed).
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.stats import binomtest

from switch_app.eval.metrics import METRIC_NAMES, pooled_means
from switch_app.eval.trials import TrialResult

COLUMNS: tuple[tuple[str, str, bool], ...] = (
    ("ssr", "SSR (%) ↑", True),
    ("nr", "NR ↑", True),
    ("g_mpbpe", "E_g-mpbpe (m) ↓", False),
    ("mpbpe", "E_mpbpe (m) ↓", False),
    ("mpjpe", "E_mpjpe (rad) ↓", False),
    ("mpjve", "E_mpjve (rad/frame) ↓", False),
    ("mpbve", "E_mpbve (m/frame) ↓", False),
    ("mpbae", "E_mpbae (m/frame²) ↓", False),
)
"""Paper Table I columns: (key, header, higher is better)."""
EXTRA_COLUMNS = (
    ("ssr_ci", "SSR 95 % CI"),
    ("switch_rate", "switches ok (%)"),
    ("time_to_reach", "t_reach (s)"),
    ("falls", "falls"),
    ("falls_per_min", "falls/min"),
    ("estops", "e-stops"),
    ("recoveries", "recoveries"),
    ("swing_air", "swing air (%)"),
    ("swing_air_by_skill", "swing air by skill (% of frames)"),
)
"""Columns after the paper's: SSR's interval, per-switch success, mean time to reach a
target, event counts, and how often the robot's foot was off the floor where the
reference's swung (``metrics.swing_air``): a policy that shuffles, or sways on both feet
through a kick, completes its trials with a low swing air."""
CONFIDENCE = 0.95
"""Level of the Wilson score intervals given with SSR and the recovery rate."""


def success_interval(successes: int, trials: int) -> tuple[float, float]:
    """Return the Wilson score interval (%) of a success rate at :data:`CONFIDENCE`.

    With 50 trials a level, 49 successes give 89.5-99.6 %: two policies (or two versions of
    the library) whose SSRs differ by a few points are not told apart by one seed's trials.
    """
    if trials == 0:
        return (float("nan"), float("nan"))
    ci = binomtest(successes, trials).proportion_ci(confidence_level=CONFIDENCE, method="wilson")
    return (100.0 * float(ci.low), 100.0 * float(ci.high))


@dataclass(frozen=True)
class LevelSummary:
    """One table row: a policy on one level."""

    policy: str
    level: str
    trials: int
    ssr: float
    """Trials that reached every target and never failed, %."""
    ssr_ci: tuple[float, float]
    """Wilson score interval of SSR at :data:`CONFIDENCE`, %."""
    switch_rate: float
    """Commanded targets reached (before any failure), %."""
    time_to_reach: float
    """Mean time from command to reaching a target, over reached targets, s."""
    nr: float
    g_mpbpe: float
    mpbpe: float
    mpjpe: float
    mpjve: float
    mpbve: float
    mpbae: float
    falls: int
    falls_per_min: float
    """Falls per minute of simulated time (meaningful with ``--trial.no-stop-on-failure``,
    where a trial goes on through e-stop and recovery instead of ending at its failure)."""
    estops: int
    recoveries: int
    frames: int
    """Imitation frames pooled into NR and the position errors."""
    swing_air: float = float("nan")
    """Frames of the reference's foot swings on which the robot's foot was off the floor, %
    (pooled over the level's trials, ``TrialResult.swings``)."""
    swing_air_by_skill: dict[str, float] = field(default_factory=dict)
    """The same per reference skill, in order of first appearance, %."""
    swing_frames_by_skill: dict[str, int] = field(default_factory=dict)
    """Swing frames each of those is over: level trials end soon after their last target
    is reached, so a seed's 50 trials hold a few hundred per skill, an easy level fewer."""
    estops_by_entry: dict[str, dict] = field(default_factory=dict)
    """Where the e-stops came from (:func:`estops_by_entry`)."""


def _mean(xs: Sequence[float]) -> float:
    return float(np.mean(xs)) if len(xs) else float("nan")


def summarise_level(policy: str, level: str, results: Sequence[TrialResult]) -> LevelSummary:
    """Pool one (policy, level) group of trials into a table row."""
    means = pooled_means([r.sums for r in results])
    reached = [ok for r in results for ok in r.reached]
    times = [t for r in results for t in r.time_to_reach if t is not None]
    falls = sum(r.falls for r in results)
    wins = [bool(r.success) for r in results]
    return LevelSummary(
        policy=policy,
        level=level,
        trials=len(results),
        ssr=100.0 * _mean([float(w) for w in wins]),
        ssr_ci=success_interval(sum(wins), len(wins)),
        switch_rate=100.0 * _mean([float(x) for x in reached]),
        time_to_reach=_mean(times),
        nr=means["nr"],
        **{k: means[k] for k in METRIC_NAMES},
        falls=falls,
        falls_per_min=60.0 * falls / max(sum(r.duration for r in results), 1e-9),
        estops=sum(r.estops for r in results),
        recoveries=sum(r.recoveries for r in results),
        frames=sum(r.sums["nr"][1] for r in results),
        **_swing_air(results),
        estops_by_entry=estops_by_entry(results),
    )


def _swing_air(results: Sequence[TrialResult]) -> dict:
    """Pool the trials' swing counts into ``swing_air`` and ``swing_air_by_skill`` (%)."""
    pooled: dict[str, list[int]] = {}
    for r in results:
        for skill, (air, n) in r.swings.items():
            acc = pooled.setdefault(skill, [0, 0])
            acc[0], acc[1] = acc[0] + air, acc[1] + n
    air, n = sum(a for a, _ in pooled.values()), sum(m for _, m in pooled.values())
    return {
        "swing_air": 100.0 * air / n if n else float("nan"),
        "swing_air_by_skill": {k: 100.0 * a / m for k, (a, m) in pooled.items()},
        "swing_frames_by_skill": {k: m for k, (_, m) in pooled.items()},
    }


def summarise(results: Sequence[TrialResult]) -> list[LevelSummary]:
    """Group results by (policy, level), keeping first-seen order, and summarise each."""
    groups: dict[tuple[str, str], list[TrialResult]] = {}
    for r in results:
        groups.setdefault((r.policy, r.plan.level), []).append(r)
    return [summarise_level(p, lv, rs) for (p, lv), rs in groups.items()]


# --- markdown -----------------------------------------------------------------------------------
def _fmt_interval(ci: tuple[float, float]) -> str:
    return "–" if math.isnan(ci[0]) else f"{ci[0]:.0f}–{ci[1]:.0f}"


def _fmt(v: float | tuple[float, float], key: str) -> str:
    if isinstance(v, tuple):
        return _fmt_interval(v)
    if isinstance(v, float) and math.isnan(v):
        return "–"
    if key in ("falls", "estops", "recoveries"):
        return str(int(v))
    return (
        f"{v:.2f}"
        if key in ("ssr", "switch_rate", "time_to_reach", "falls_per_min", "swing_air")
        else f"{v:.3f}"
    )


def _best(rows: Sequence[LevelSummary], key: str, higher: bool) -> float | None:
    vals = [getattr(r, key) for r in rows if not math.isnan(getattr(r, key))]
    if len(rows) < 2 or not vals:
        return None
    return max(vals) if higher else min(vals)


def _by_skill(r: LevelSummary) -> str:
    """``walk 4 (388), kick 8 (197)``: swing air per skill, % (of that many swing frames)."""
    cells = [f"{k} {v:.0f} ({r.swing_frames_by_skill[k]})" for k, v in r.swing_air_by_skill.items()]
    return ", ".join(cells) or "–"


def _row(r: LevelSummary, peers: Sequence[LevelSummary]) -> str:
    cells = [f"{r.policy} (n={r.trials})"]
    for key, _, higher in COLUMNS:
        text, best = _fmt(getattr(r, key), key), _best(peers, key, higher)
        cells.append(f"**{text}**" if best is not None and text == _fmt(best, key) else text)
    for key, _ in EXTRA_COLUMNS:
        cells.append(_by_skill(r) if key == "swing_air_by_skill" else _fmt(getattr(r, key), key))
    return "| " + " | ".join(cells) + " |"


def markdown_table(rows: Sequence[LevelSummary]) -> str:
    """Render rows in the paper's layout: a section per level, a row per policy, best in bold."""
    headers = ["Method", *(h for _, h, _ in COLUMNS), *(h for _, h in EXTRA_COLUMNS)]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    levels = list(dict.fromkeys(r.level for r in rows))
    for lv in levels:
        peers = [r for r in rows if r.level == lv]
        lines.append(f"| ***{lv.title()}*** |" + " |" * (len(headers) - 1))
        lines += [_row(r, peers) for r in peers]
    return "\n".join(lines) + "\n"


# --- JSON ---------------------------------------------------------------------------------------
def _clean(x):
    """Make floats JSON-safe (NaN -> None) through nested containers."""
    if isinstance(x, float):
        return None if math.isnan(x) or math.isinf(x) else x
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        return _clean(x.item())
    return x


def report_dict(rows: Sequence, results: Sequence, meta: dict) -> dict:
    """Return the JSON report: run settings, table rows and per-trial results."""
    return _clean(
        {
            "meta": meta,
            "rows": [asdict(r) for r in rows],
            "trials": [r.to_dict() for r in results],
        }
    )


def write_json(path: Path, report: dict) -> Path:
    """Write a report dict as indented JSON."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=1) + "\n")
    return path


# --- push recovery ------------------------------------------------------------------------------
@dataclass(frozen=True)
class RecoverySummary:
    """Push-recovery scenario (paper Fig. 5) for one policy and one recovery mode."""

    policy: str
    mode: str
    """``scheduler`` (e-stop + replanning) or ``none`` (the reference keeps playing)."""
    trials: int
    fell: float
    """Trials in which the push knocked the robot over, %."""
    on_back: float
    """Trials whose fall ended lying on the back (where the built-in get_up starts), %."""
    stood_up: float
    """Trials in which the robot stood up again after its fall, %."""
    recovery_rate: float
    """Trials that resumed tracking the commanded skill, %."""
    recovery_ci: tuple[float, float]
    """Wilson score interval of the recovery rate at :data:`CONFIDENCE`, %."""
    time_to_resume: float
    """Mean time from the push to resumed tracking, over recovered trials, s."""
    estops: int
    by_landing: dict[str, tuple[int, int]] = field(default_factory=dict)
    """Landing (back / front / side) -> (trials that resumed, trials that landed so)."""
    estops_by_entry: dict[str, dict] = field(default_factory=dict)
    """Where the e-stops came from (:func:`estops_by_entry`)."""


def summarise_recovery(results: Sequence[TrialResult]) -> list[RecoverySummary]:
    """Group push-recovery results by (policy, mode)."""
    groups: dict[tuple[str, str], list[TrialResult]] = {}
    for r in results:
        groups.setdefault((r.policy, r.mode), []).append(r)
    out = []
    for (policy, mode), rs in groups.items():
        times = [r.resume_time for r in rs if r.resume_time is not None]
        resumed = [r.resume_time is not None for r in rs]
        out.append(
            RecoverySummary(
                policy=policy,
                mode=mode,
                trials=len(rs),
                fell=100.0 * _mean([float(r.falls > 0) for r in rs]),
                on_back=100.0 * _mean([float(r.landed == "back") for r in rs]),
                stood_up=100.0 * _mean([float(r.stood_up) for r in rs]),
                recovery_rate=100.0 * _mean([float(x) for x in resumed]),
                recovery_ci=success_interval(sum(resumed), len(resumed)),
                time_to_resume=_mean(times),
                estops=sum(r.estops for r in rs),
                by_landing=_by_landing(rs),
                estops_by_entry=estops_by_entry(rs),
            )
        )
    return out


ENTRY_BIN_FRAMES = 50
"""Width of the entry-frame bins of :func:`estops_by_entry` (1 s of a 50 fps clip)."""


def estops_by_entry(results: Sequence[TrialResult]) -> dict[str, dict]:
    """Count the e-stops by the skill and frame the scheduler last entered before each.

    Returns ``{skill: {"estops": n, "frames": {"100-149": k, ...}}}``, most e-stops first,
    the frames in bins of :data:`ENTRY_BIN_FRAMES`; e-stops before any path count under
    ``"-"``. A skill whose entries keep being lost at the same frames names the range to
    train (``train.sampling.focus``).
    """
    counts: dict[str, Counter[int]] = {}  # skill -> first frame of the bin (-1: none) -> n
    for r in results:
        for _, skill, frame in r.estop_entries:
            b = -1 if frame is None else frame // ENTRY_BIN_FRAMES * ENTRY_BIN_FRAMES
            counts.setdefault(skill or "-", Counter())[b] += 1
    out = {}
    for skill, bins in sorted(counts.items(), key=lambda kv: (-kv[1].total(), kv[0])):
        frames = {
            "-" if b < 0 else f"{b}-{b + ENTRY_BIN_FRAMES - 1}": k
            for b, k in sorted(bins.items(), key=lambda kv: (-kv[1], kv[0]))
        }
        out[skill] = {"estops": bins.total(), "frames": frames}
    return out


def estop_entry_lines(rows: Sequence) -> str:
    """One line per table row: its e-stops by last entry, the two busiest frame bins each.

    E.g. ``v98 (scheduler): e-stops after entries in get_up 70 (100-149: 45, 500-549: 13),
    kick 41 (100-149: 29, 50-99: 9)``; empty when no row has an e-stop.
    """
    lines = []
    for r in rows:
        if not r.estops_by_entry:
            continue
        label = f"{r.policy} ({r.level if isinstance(r, LevelSummary) else r.mode})"
        parts = []
        for skill, e in r.estops_by_entry.items():
            top = ", ".join(f"{f}: {k}" for f, k in list(e["frames"].items())[:2])
            parts.append(f"{skill} {e['estops']} ({top})")
        lines.append(f"{label}: e-stops after entries in " + ", ".join(parts))
    return "\n".join(lines)


def _by_landing(rs: Sequence[TrialResult]) -> dict[str, tuple[int, int]]:
    """Landing -> (resumed, landed) over the trials that fell, in back / front / side order."""
    out = {}
    for side in ("back", "front", "side"):
        landed = [r for r in rs if r.landed == side]
        if landed:
            out[side] = (sum(r.resume_time is not None for r in landed), len(landed))
    return out


def recovery_table(rows: Sequence[RecoverySummary]) -> str:
    """Markdown table of the push-recovery scenario."""
    lines = [
        "| Method | recovery | fell (%) | on back (%) | stood up (%) | recovered (%) ↑ "
        "| recovered 95 % CI | time to resume (s) ↓ | e-stops | recovered by landing |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        t = "–" if math.isnan(r.time_to_resume) else f"{r.time_to_resume:.2f}"
        land = ", ".join(f"{k} {a}/{n}" for k, (a, n) in r.by_landing.items()) or "–"
        lines.append(
            f"| {r.policy} (n={r.trials}) | {r.mode} | {r.fell:.1f} | {r.on_back:.1f} "
            f"| {r.stood_up:.1f} | {r.recovery_rate:.1f} | {_fmt_interval(r.recovery_ci)} "
            f"| {t} | {r.estops} | {land} |"
        )
    return "\n".join(lines) + "\n"


# --- plots --------------------------------------------------------------------------------------
def plot_levels(rows: Sequence[LevelSummary], path: Path) -> Path:
    """Plot grouped bars per metric: one group per level, one bar per policy.

    SSR's bars carry their Wilson intervals (:data:`CONFIDENCE`) as error bars.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    levels = list(dict.fromkeys(r.level for r in rows))
    policies = list(dict.fromkeys(r.policy for r in rows))
    fig, axes = plt.subplots(2, 4, figsize=(16, 6.5))
    width = 0.8 / max(len(policies), 1)
    x = np.arange(len(levels))
    for ax, (key, header, _) in zip(axes.flat, COLUMNS, strict=True):
        for i, p in enumerate(policies):
            by_level = {r.level: getattr(r, key) for r in rows if r.policy == p}
            vals = np.array([by_level.get(lv, np.nan) for lv in levels])
            yerr = None
            if key == "ssr":
                cis = {r.level: r.ssr_ci for r in rows if r.policy == p}
                lo_hi = np.array([cis.get(lv, (np.nan, np.nan)) for lv in levels]).reshape(-1, 2)
                yerr = np.stack([vals - lo_hi[:, 0], lo_hi[:, 1] - vals])
            offset = (i - (len(policies) - 1) / 2) * width
            ax.bar(x + offset, vals, width, label=p, yerr=yerr, capsize=3)
        ax.set_xticks(x, levels)
        ax.set_title(header)
        if key == "ssr":
            ax.set_ylim(0, 105)
    axes.flat[0].legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_errors_over_time(
    results: Sequence[TrialResult], path: Path, per_group: int = 2, threshold: float = 0.5
) -> Path:
    """E_mpbpe over time for the first trials of each (policy, level) with their events."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown: dict[tuple[str, str, str], list[TrialResult]] = {}
    for r in results:
        if r.series is not None:
            shown.setdefault((r.policy, r.mode, r.plan.level), []).append(r)
    groups = [(k, rs[:per_group]) for k, rs in shown.items()]
    fig, axes = plt.subplots(max(len(groups), 1), 1, figsize=(11, 2.4 * max(len(groups), 1)))
    for ax, ((policy, mode, level), rs) in zip(np.atleast_1d(axes), groups, strict=False):
        for r in rs:
            line = ax.plot(r.series["t"], r.series["mpbpe"], lw=1.0, label=_trial_label(r))[0]
            for t, kind, _ in r.marks:
                style = {"command": ":", "reached": "-", "push": "--", "estop": "-."}.get(kind)
                if style:
                    ax.axvline(t, color=line.get_color(), ls=style, lw=0.7, alpha=0.7)
        ax.axhline(threshold, color="k", lw=0.8)
        ax.set_ylabel("E_mpbpe (m)")
        ax.set_title(f"{policy} [{mode}] {level}  (: command, | reached, -- push, -. e-stop)")
        ax.legend(fontsize=7, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("t (s)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _trial_label(r: TrialResult) -> str:
    p = r.plan
    seq = " > ".join((f"{p.start_skill}@{p.start_frame}", *p.targets))
    return f"#{p.index}: {seq}" + ("" if r.success or not p.targets else " (failed)")
