"""Paired comparison of two evaluations, trial by trial (layer: eval).

Two policies evaluated with the same seed and settings run the same trials: every plan
(start frame, commanded skills, pushes) is drawn before anything runs, each from its own
generator. So "is B better than A?" is a paired question, answered by the trials on which
the two disagree: those A failed and B passed (*fixed*) against those A passed and B failed
(*broken*). McNemar's exact test gives the chance of a split at least that uneven if both
policies were equally good. Two success counts a few trials apart say little on their own:
a fine-tune that fixes 16 of 42 failed trials and breaks 18 others has moved, and not up.

Inputs are the ``report.json`` files ``switch eval --out`` writes, or folders of them (one
per seed); trials pair on (scenario, seed, level, index, mode), and a pair whose plans
differ (another library, skills or graph) is refused rather than compared.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

from scipy.stats import binomtest

PLAN_FIELDS = ("level", "index", "start_skill", "start_frame", "targets")
"""Fields every trial plan of a report carries (pushes are optional)."""


class ReportError(ValueError):
    """An eval report that cannot be read or paired; the message names the file and field."""


@dataclass(frozen=True)
class Outcome:
    """One trial of one policy: whether it succeeded, its plan, and the report it came from."""

    success: bool
    plan: dict
    source: Path
    policy: str
    """The policy's label in the report."""


TrialKey = tuple[str, int, str, int, str]
"""(scenario, seed, level, index, mode)."""


def report_files(path: Path) -> list[Path]:
    """Return ``path`` if it is a file, else the ``report.json`` files under it, sorted."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise ReportError(f"{path}: no such file or folder (expected a switch eval report.json)")
    files = sorted(path.rglob("report.json"))
    if not files:
        raise ReportError(
            f"{path}: no report.json under it (expected a `switch eval --out` folder or a "
            "folder of them)"
        )
    return files


def _read(file: Path) -> dict:
    try:
        report = json.loads(file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ReportError(f"{file}: not a readable JSON eval report ({e})") from e
    if not isinstance(report, dict):
        raise ReportError(f"{file}: expected a JSON object with 'meta' and 'trials'")
    for name, kind in (("meta", dict), ("trials", list)):
        if not isinstance(report.get(name), kind):
            raise ReportError(f"{file}: field '{name}' missing or not a {kind.__name__}")
    for name in ("seed", "scenario"):
        if name not in report["meta"]:
            raise ReportError(f"{file}: field 'meta.{name}' missing")
    return report


def _check_trial(file: Path, i: int, trial: object) -> None:
    where = f"{file}: trials[{i}]"
    if not isinstance(trial, dict):
        raise ReportError(f"{where}: expected an object")
    for name in ("policy", "mode", "success", "plan"):
        if name not in trial:
            raise ReportError(f"{where}: field '{name}' missing")
    if not isinstance(trial["success"], bool):
        raise ReportError(f"{where}.success: expected true or false, got {trial['success']!r}")
    if not isinstance(trial["plan"], dict):
        raise ReportError(f"{where}.plan: expected an object")
    for name in PLAN_FIELDS:
        if name not in trial["plan"]:
            raise ReportError(f"{where}.plan: field '{name}' missing")


def load_outcomes(path: Path, policy: str | None = None) -> dict[TrialKey, Outcome]:
    """Read every trial of one policy from the reports at ``path``, keyed for pairing.

    ``policy`` picks a label when a report compares several policies (``switch eval`` with
    ``--policy`` repeated); None takes the only one and refuses a report with more.
    """
    out: dict[TrialKey, Outcome] = {}
    for file in report_files(path):
        report = _read(file)
        for i, trial in enumerate(report["trials"]):
            _check_trial(file, i, trial)
        labels = sorted({t["policy"] for t in report["trials"]})
        if policy is None and len(labels) > 1:
            raise ReportError(f"{file}: holds policies {labels}; name one (--policy-a/-b)")
        if policy is not None and policy not in labels:
            raise ReportError(f"{file}: no trials of policy {policy!r} (it holds {labels})")
        meta = report["meta"]
        for trial in report["trials"]:
            if policy is not None and trial["policy"] != policy:
                continue
            plan = trial["plan"]
            key = (meta["scenario"], int(meta["seed"]), plan["level"], plan["index"], trial["mode"])
            if key in out:
                raise ReportError(
                    f"{file}: trial {_trial_name(key)} is also in {out[key].source} "
                    "(the same seed evaluated twice?)"
                )
            out[key] = Outcome(trial["success"], plan, file, trial["policy"])
    return out


def policy_label(outcomes: dict[TrialKey, Outcome], fallback: str) -> str:
    """Return the one policy label of ``outcomes`` (e.g. ``v77_3.35M``), else ``fallback``."""
    labels = {o.policy for o in outcomes.values()}
    return labels.pop() if len(labels) == 1 else fallback


def _trial_name(key: TrialKey) -> str:
    scenario, seed, level, index, mode = key
    tail = "" if mode == "scheduler" else f" ({mode})"
    return f"seed {seed} {level}:{index}{tail}"


def mcnemar_p(fixed: int, broken: int) -> float:
    """Two-sided exact McNemar p-value of ``fixed`` against ``broken`` discordant pairs."""
    n = fixed + broken
    return 1.0 if n == 0 else float(binomtest(min(fixed, broken), n, 0.5).pvalue)


@dataclass(frozen=True)
class GroupComparison:
    """Paired counts over one group of trials (a level, or all of them)."""

    group: str
    trials: int
    a_passed: int
    b_passed: int
    fixed: int
    """Trials A failed and B passed."""
    broken: int
    """Trials A passed and B failed."""
    p_value: float
    """Exact McNemar p of fixed against broken (1: no evidence either way)."""


@dataclass(frozen=True)
class Discordant:
    """One trial the two policies disagree on."""

    seed: int
    level: str
    index: int
    mode: str
    start: str
    """``skill@frame`` the trial starts on."""
    targets: list[str]
    fixed: bool
    """True: A failed and B passed; False: A passed and B failed."""


@dataclass(frozen=True)
class Comparison:
    """A trial-by-trial comparison of policy B against policy A."""

    a: str
    b: str
    groups: list[GroupComparison]
    """One row per level in plan order, then ``all``."""
    by_start_skill: dict[str, tuple[int, int]]
    """Start skill -> (fixed, broken)."""
    discordant: list[Discordant]
    unpaired: tuple[int, int] = (0, 0)
    """Trials only in A, only in B (other seeds or levels); left out of every count."""
    seeds: list[int] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def compare(
    a: dict[TrialKey, Outcome], b: dict[TrialKey, Outcome], name_a: str = "A", name_b: str = "B"
) -> Comparison:
    """Pair the trials of ``a`` and ``b`` and count where they disagree."""
    keys = [k for k in a if k in b]
    if not keys:
        raise ReportError(
            f"no trial of {name_a} pairs with one of {name_b}: the reports need the same "
            "scenario, seeds, levels and modes"
        )
    for key in keys:
        pa, pb = a[key].plan, b[key].plan
        if any(pa[f] != pb[f] for f in PLAN_FIELDS) or pa.get("pushes") != pb.get("pushes"):
            raise ReportError(
                f"trial {_trial_name(key)} has different plans in {a[key].source} and "
                f"{b[key].source} (start {pa['start_skill']}@{pa['start_frame']} against "
                f"{pb['start_skill']}@{pb['start_frame']}): evaluated with other settings or "
                "libraries, so the trials are not pairs"
            )
    levels = list(dict.fromkeys(k[2] for k in keys))
    groups = [_group(lv, [k for k in keys if k[2] == lv], a, b) for lv in levels]
    groups.append(_group("all", keys, a, b))
    discordant, by_skill = [], Counter()
    for key in sorted(k for k in keys if a[k].success != b[k].success):
        _, seed, level, index, mode = key
        plan, fixed = a[key].plan, b[key].success
        skill = plan["start_skill"]
        by_skill[skill, fixed] += 1
        discordant.append(
            Discordant(
                seed, level, index, mode, f"{skill}@{plan['start_frame']}", plan["targets"], fixed
            )
        )
    skills = sorted({s for s, _ in by_skill})
    return Comparison(
        a=name_a,
        b=name_b,
        groups=groups,
        by_start_skill={s: (by_skill[s, True], by_skill[s, False]) for s in skills},
        discordant=discordant,
        unpaired=(len(a.keys() - b.keys()), len(b.keys() - a.keys())),
        seeds=sorted({k[1] for k in keys}),
    )


def _group(name: str, keys: list[TrialKey], a: dict, b: dict) -> GroupComparison:
    fixed = sum(1 for k in keys if b[k].success and not a[k].success)
    broken = sum(1 for k in keys if a[k].success and not b[k].success)
    return GroupComparison(
        group=name,
        trials=len(keys),
        a_passed=sum(a[k].success for k in keys),
        b_passed=sum(b[k].success for k in keys),
        fixed=fixed,
        broken=broken,
        p_value=mcnemar_p(fixed, broken),
    )


def comparison_table(c: Comparison) -> str:
    """Markdown: paired counts per level, then fixed / broken by start skill."""
    lines = [
        f"| trials | n | {c.a} passed | {c.b} passed | fixed (A fail, B pass) | "
        "broken (A pass, B fail) | McNemar p |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in c.groups:
        name = f"**{g.group}**" if g.group == "all" else g.group
        lines.append(
            f"| {name} | {g.trials} | {g.a_passed} | {g.b_passed} | {g.fixed} | {g.broken} | "
            f"{g.p_value:.3f} |"
        )
    if c.by_start_skill:
        lines += ["", "| start skill | fixed | broken |", "|---|---|---|"]
        lines += [f"| {s} | {f} | {b} |" for s, (f, b) in c.by_start_skill.items()]
    return "\n".join(lines)


def rerun_hints(c: Comparison) -> list[str]:
    """``--seed S --only level:index,...`` per seed, to re-run the discordant trials."""
    by_seed: dict[int, list[str]] = {}
    for d in c.discordant:
        by_seed.setdefault(d.seed, []).append(f"{d.level}:{d.index}")
    return [f"--seed {s} --only {','.join(ids)}" for s, ids in sorted(by_seed.items())]
