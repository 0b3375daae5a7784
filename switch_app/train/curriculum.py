"""The paper's three training curricula as pure schedules of training progress (layer: train).

Progress is env steps done / step budget, in [0, 1]. Each schedule ramps linearly from its
start to its end value between ``ramp[0]`` and ``ramp[1]`` and holds the end value after it, so
the last part of training runs at the final difficulty (paper Sec. III-B, "Skills Training
Curriculum"). With curricula off every value sits at its end (final) value from the start.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CurriculumCfg:
    """Start/end values of the three curricula and the progress window they ramp over."""

    aug_prob: tuple[float, float] = (0.1, 0.5)
    """Probability that a reset draws a cross-skill (augmented) trajectory: start, end."""
    penalty_scale: tuple[float, float] = (0.1, 1.0)
    """Multiplier of the penalty and regularisation reward terms: start, end."""
    termination_threshold: tuple[float, float] = (0.8, 0.3)
    """Mean keypoint error that ends an episode, m: start (generous), end (tight)."""
    ramp: tuple[float, float] = (0.0, 0.8)
    """Progress at which the ramps start and end."""


def ramp_fraction(progress: float, ramp: tuple[float, float]) -> float:
    """Return how far (0..1) ``progress`` is through the ramp window."""
    lo, hi = ramp
    if hi <= lo:
        return 1.0 if progress >= lo else 0.0
    return min(1.0, max(0.0, (progress - lo) / (hi - lo)))


def linear_schedule(
    progress: float, values: tuple[float, float], ramp: tuple[float, float]
) -> float:
    """Interpolate ``values`` (start, end) linearly over the ramp window."""
    a, b = values
    return a + (b - a) * ramp_fraction(progress, ramp)


def aug_prob(cfg: CurriculumCfg, progress: float) -> float:
    """Skill augmentation curriculum: share of augmented trajectories."""
    return linear_schedule(progress, cfg.aug_prob, cfg.ramp)


def penalty_scale(cfg: CurriculumCfg, progress: float) -> float:
    """Reward penalty curriculum: scale of penalty and regularisation terms."""
    return linear_schedule(progress, cfg.penalty_scale, cfg.ramp)


def termination_threshold(cfg: CurriculumCfg, progress: float) -> float:
    """Termination curriculum: keypoint error threshold, m."""
    return linear_schedule(progress, cfg.termination_threshold, cfg.ramp)


def curriculum_values(
    cfg: CurriculumCfg, progress: float, enabled: bool = True, augment: bool = True
) -> dict[str, float]:
    """Return all curriculum values at ``progress``; disabled = final values, no SG = no aug."""
    p = progress if enabled else 1.0
    return {
        "aug_prob": aug_prob(cfg, p) if augment else 0.0,
        "penalty_scale": penalty_scale(cfg, p),
        "termination_threshold": termination_threshold(cfg, p),
    }
