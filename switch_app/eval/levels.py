"""Trial plans for the paper's difficulty levels and the push-recovery scenario (layer: eval).

Easy / medium / hard = 1 / 2 / 3 skill switches (paper Sec. IV-A "Evaluation Tasks"). Every
trial starts at a random frame of a random skill that differs from its first target, then
commands a random target sequence with no immediate repeats. Optional random pushes (the
paper's 25 N perturbation) are drawn into the plan, so a plan alone fixes a trial: each plan
has its own generator seeded by (seed, level, index), independent of worker assignment.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

LEVELS: dict[str, int] = {"easy": 1, "medium": 2, "hard": 3}
"""Level name -> number of skill switches per trial."""


@dataclass(frozen=True)
class PushEvent:
    """One external push on the torso."""

    t: float
    """Start time from the trial start, s."""
    force: tuple[float, float, float]
    """World-frame force, N."""
    duration: float
    """How long it acts, s."""


@dataclass(frozen=True)
class PushCfg:
    """Random perturbation pushes during level trials (paper Fig. 4: 25 N)."""

    force: float = 0.0
    """Horizontal push magnitude, N; 0 disables pushes."""
    duration: float = 0.2
    """Duration of each push, s."""
    interval: tuple[float, float] = (1.5, 3.0)
    """Uniform range of the time between push starts, s."""
    first: float = 1.0
    """Earliest push start, s (after the robot settled on its start state)."""


@dataclass(frozen=True)
class TrialPlan:
    """Everything random about one trial, fixed before it runs."""

    level: str
    """Level name (``easy``/``medium``/``hard``, or a scenario name)."""
    index: int
    """Trial number within the level."""
    start_skill: str
    """Skill whose frame the robot and reference start on."""
    start_frame: int
    """Frame index within ``start_skill``."""
    targets: tuple[str, ...]
    """Skills commanded in order; targets[0] != start_skill, no immediate repeats."""
    pushes: tuple[PushEvent, ...] = ()
    """Pushes in time order."""


def parse_levels(text: str) -> tuple[str, ...]:
    """Split ``easy,medium,hard`` into level names; reject unknown ones."""
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [n for n in names if n not in LEVELS]
    if bad or not names:
        raise ValueError(f"unknown levels {bad or text!r}; choose from {', '.join(LEVELS)}")
    return names


def plan_rng(seed: int, level: str, index: int) -> np.random.Generator:
    """Return the generator of one trial: a pure function of (seed, level, index)."""
    tag = list(LEVELS).index(level) if level in LEVELS else len(LEVELS) + sum(map(ord, level))
    return np.random.default_rng([seed, tag, index])


def sample_targets(
    rng: np.random.Generator, skills: Sequence[str], start: str, n: int
) -> tuple[str, ...]:
    """Draw ``n`` targets: the first differs from ``start``, each differs from the previous."""
    out: list[str] = []
    prev = start
    for _ in range(n):
        choices = [s for s in skills if s != prev]
        prev = choices[int(rng.integers(len(choices)))]
        out.append(prev)
    return tuple(out)


def sample_pushes(rng: np.random.Generator, cfg: PushCfg, horizon: float) -> tuple[PushEvent, ...]:
    """Random horizontal pushes of ``cfg.force`` N in random directions until ``horizon`` s."""
    if cfg.force <= 0:
        return ()
    out, t = [], cfg.first + rng.uniform(0.0, cfg.interval[0])
    while t < horizon:
        a = rng.uniform(-np.pi, np.pi)
        f = (float(cfg.force * np.cos(a)), float(cfg.force * np.sin(a)), 0.0)
        out.append(PushEvent(float(t), f, cfg.duration))
        t += rng.uniform(*cfg.interval)
    return tuple(out)


def make_plan(
    level: str,
    index: int,
    seed: int,
    skill_len: dict[str, int],
    push: PushCfg = PushCfg(),
    horizon: float = 60.0,
) -> TrialPlan:
    """Draw one level trial over skills ``skill_len`` (name -> frames)."""
    rng = plan_rng(seed, level, index)
    skills = list(skill_len)
    if len(skills) < 2:
        raise ValueError("a skill switch needs at least two skills")
    start = skills[int(rng.integers(len(skills)))]
    frame = int(rng.integers(skill_len[start]))
    targets = sample_targets(rng, skills, start, LEVELS[level])
    return TrialPlan(level, index, start, frame, targets, sample_pushes(rng, push, horizon))


def make_plans(
    levels: Sequence[str],
    trials: int,
    seed: int,
    skill_len: dict[str, int],
    push: PushCfg = PushCfg(),
    horizon: float = 60.0,
) -> list[TrialPlan]:
    """Draw ``trials`` plans per level, level-major."""
    return [
        make_plan(lv, i, seed, skill_len, push, horizon) for lv in levels for i in range(trials)
    ]


def trial_id(plan: TrialPlan) -> str:
    """Return a plan's ``level:index`` id (what ``switch eval --only`` takes)."""
    return f"{plan.level}:{plan.index}"


def select_trials(plans: Sequence[TrialPlan], only: str) -> list[TrialPlan]:
    """Keep the plans named in ``only`` (``medium:3,hard:41``), in plan order.

    The plans are drawn first, so a selected trial is the same trial, start and targets, as
    in the full run of its seed (each plan has its own generator).
    """
    want = [s.strip() for s in only.split(",") if s.strip()]
    have = {trial_id(p): p for p in plans}
    bad = [w for w in want if w not in have]
    if bad or not want:
        first = next(iter(have), "easy:0")
        raise ValueError(
            f"--only: no trials {bad or only!r} among the plans drawn; expected level:index "
            f"ids such as {first!r} within --levels and --trials"
        )
    keep = set(want)
    return [p for p in plans if trial_id(p) in keep]


@dataclass(frozen=True)
class PushRecoveryCfg:
    """The paper's Fig. 5: a push that knocks the robot over during a kick."""

    skill: str = "kick"
    """Skill being executed (and commanded again after the fall)."""
    force: float = 500.0
    """Push magnitude, N (horizontal, random direction)."""
    duration: float = 0.2
    """Push duration, s."""
    at: tuple[float, float] = (0.8, 1.6)
    """Uniform range of the push start after the trial start, s."""


def make_push_recovery_plans(trials: int, seed: int, cfg: PushRecoveryCfg) -> list[TrialPlan]:
    """Draw push-recovery trials: start on frame 0 of the kick, one big push, no switches."""
    plans = []
    for i in range(trials):
        rng = plan_rng(seed, "push-recovery", i)
        t = float(rng.uniform(*cfg.at))
        a = rng.uniform(-np.pi, np.pi)
        f = (float(cfg.force * np.cos(a)), float(cfg.force * np.sin(a)), 0.0)
        push = PushEvent(t, f, cfg.duration)
        plans.append(TrialPlan("push-recovery", i, cfg.skill, 0, (), (push,)))
    return plans
