"""TrainConfig: the training experiment as one frozen dataclass tree, and presets (layer: train).

Presets are the paper's ablations (Sec. IV-A): Base = single-skill data only; +SG = skill-graph
augmented trajectories without buffer nodes; +B = with buffer nodes; +C = the three curricula;
Switch = all of them. They differ only in :class:`AblationCfg`, so an ablation compares like
with like. Build variants with the factories and ``dataclasses.replace``.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from switch_app.sim.env import EnvCfg, LyingStartCfg, TerminationCfg
from switch_app.sim.rewards import RewardTerm
from switch_app.train.curriculum import CurriculumCfg
from switch_app.train.sampling import SamplingCfg

FALLEN_STATES = "robots/g1/fallen_states.npz"
"""States the runtime left the robot in after 500 N pushes (``switch fallen``, 300 states
from 117 pushes with the v8 policy: 201 on the back, 75 on the front, 24 on a side)."""

MAX_EPISODE_S = 16.0
"""Training episode cap, s: longer than the longest built-in clip (get_up, 15.1 s), so an
episode started on a fall can play the whole get-up. At 10 s (sessions 1-6) a lying start
timed out before get_up's rise (11-15 s), so the rise was trained only from starts already
sitting. Three warm-started runs at 10 s lost get_up from held-out real falls within 1 M steps
(52 % -> 0-9 %, the failures in the rise); at 16 s (run v23) it stayed at 38-69 % over 6 M
steps with 20-trial level SSR back at the shipped policy's (session 7, TRAINING.md)."""

REFERENCE_DT = 0.02
"""Policy step (s) for which the PPO discounting and the action-rate weight are tuned (50 Hz)."""


@dataclass(frozen=True)
class PpoCfg:
    """PPO hyper-parameters (rsl_rl ``PPO``) and the actor/critic networks."""

    actor_hidden_dims: tuple[int, ...] = (256, 128)
    """Actor MLP hidden layer sizes."""
    critic_hidden_dims: tuple[int, ...] = (256, 128)
    """Critic MLP hidden layer sizes."""
    activation: str = "elu"
    """Hidden activation (rsl_rl name)."""
    init_std: float = 0.25
    """Initial action std; 1.0 lets the action-rate penalty dominate and the policy learns to end
    episodes early, and 0.5 costs ~-7/step in action rate at full penalty scale."""
    obs_normalization: bool = False
    """Empirical (running mean/std) observation normaliser in front of both networks. Off by
    default: 52 of the 360 actor features are nearly constant (e.g. wrist reference joints) and
    (x - mean) / (std + 0.01) turns their rare changes into inputs of 10-30 (TRAINING.md)."""
    normalizer_samples: int | None = 500_000
    """Freeze the normaliser after this many samples (None: never). Measured: a normaliser that
    keeps drifting shifts the old policy's log-probs enough that the KL-adaptive learning rate
    sits at its floor (KL ~0.05 before any gradient step) and clip fractions reach 0.75."""
    num_steps_per_env: int = 32
    """Policy steps per env per rollout (32 x 0.02 s = 0.64 s; with 128 envs, 4096 samples)."""
    num_learning_epochs: int = 3
    """Passes over each rollout."""
    num_mini_batches: int = 4
    """Mini-batches per pass."""
    clip_param: float = 0.2
    """PPO ratio clip (also the value clip)."""
    gamma: float = 0.99
    """Discount per policy step at ``REFERENCE_DT``."""
    lam: float = 0.95
    """GAE lambda per policy step at ``REFERENCE_DT``."""
    value_loss_coef: float = 1.0
    """Weight of the value loss."""
    entropy_coef: float = 0.001
    """Weight of the entropy bonus (0.005 let the action std grow and the policy shake)."""
    learning_rate: float = 1e-3
    """Adam learning rate (initial value under the adaptive schedule)."""
    schedule: str = "adaptive"
    """``adaptive`` (KL-driven learning rate) or ``fixed``."""
    desired_kl: float = 0.02
    """KL target of the adaptive schedule. With CPU-sized batches (64 envs x 24 steps) one Adam
    step moves the 29-D Gaussian a lot, so 0.01 pins the rate near its 1e-5 floor; at 0.02 it
    settles near 1e-4 (fixed 1e-3 gave KL 0.3, clip fraction 0.87)."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip."""
    symmetry_augmentation: bool = False
    """Append the left-right mirror of every mini-batch sample (rsl_rl ``Symmetry``, Mittal et
    al. 2024): twice the samples per update for the G1's mirror symmetry, at twice the update
    cost."""
    mirror_loss_coef: float = 0.0
    """Weight of rsl_rl's mirror loss (the policy disagreeing with its own mirror image); 0: off."""


@dataclass(frozen=True)
class AblationCfg:
    """The paper's ablation switches; a preset sets exactly these."""

    skill_graph: bool = True
    """SG: train on cross-skill (augmented) trajectories as well as single skills."""
    buffers: bool = True
    """B: insert the edges' buffer nodes between the two skills (needs ``skill_graph``)."""
    curricula: bool = True
    """C: ramp skill augmentation, penalty scale and termination threshold over training;
    off = their final values throughout."""


@dataclass(frozen=True)
class TrainConfig:
    """One training run: env, PPO, curricula, sampling, budget and bookkeeping."""

    env: EnvCfg = field(
        default_factory=lambda: EnvCfg(
            num_envs=256,
            max_episode_s=MAX_EPISODE_S,
            lying_start=LyingStartCfg(
                joint_std=0.2, tilt_std=0.15, fallen_states=FALLEN_STATES, fallen_prob=0.5
            ),
            termination=TerminationCfg(anchor_tilt_threshold=1.0),
        )
    )
    """Tracking env (its ``num_envs`` is the PPO batch width; 256 since session 5, whose runs
    all used it at about 3.3 k steps/s on one core). Lying starts are perturbed so
    get_up is learned from fallen poses, not only from its own first frames: half start from
    real falls (``FALLEN_STATES``), half from get_up's frames with scattered limbs. The anchor-tilt
    termination (1.0, about 60 deg) ends episodes where the torso lies while the reference
    sits, or the reverse: the keypoint threshold (0.3 m) lets that pass, and session 4 found
    the policy sitting through both get_up's sit-up and lie_down's lie-back."""
    ppo: PpoCfg = field(default_factory=PpoCfg)
    """PPO and networks."""
    curriculum: CurriculumCfg = field(default_factory=CurriculumCfg)
    """Curriculum schedules over training progress."""
    sampling: SamplingCfg = field(default_factory=SamplingCfg)
    """Start-frame and transition sampling."""
    ablation: AblationCfg = field(default_factory=AblationCfg)
    """Which of SG / B / C are on (set by the preset)."""
    critic_warmup_steps: int = 0
    """Env steps at the start of a run in which only the critic learns (actor frozen, learning
    rate held). For a warm start whose critic was trained beside another actor (v14's
    ``train_state.pt`` paired its 1.98 M actor with its 3.96 M critic; v29, warm-started from
    it, used 200 000)."""
    anchor_decay: float = 0.0
    """Share of the actor's weight change since the warm start (``--init-from``) undone after
    every update: ``w <- w + anchor_decay * (w_start - w)`` (L2-SP, Li et al. 2018, decoupled
    like AdamW's weight decay but toward the start). A change PPO keeps making survives; one
    it makes once decays with a half-life of ln 2 / anchor_decay updates. 0: off. Every warm
    start of sessions 7-9 lost skills the shipped policy had (the get-up from real falls
    within 0.4 M steps at any step size, switching in the levels) while PPO worked on the
    sampler's hard segments. Needs ``--init-from``; logged as ``loss/anchor_distance``."""
    warm_std: float | None = None
    """Action std the actor starts from after ``--init-from`` (None: the source's). The
    warm starts of session 14 began at the shipped policy's 0.13 (0.045 rad at the knee),
    while v29's knee action in lie_down's squat sits 0.6-1.0 above the reference's (it pushes
    into the sit); a larger std explores further. Set before the anchor is taken, so
    ``anchor_decay`` holds the std near this value as it holds the weights."""
    total_steps: int = 20_000_000
    """Budget in env steps (all envs together); training progress = steps done / this."""
    seed: int = 0
    """Seeds torch and every numpy generator of the run (overrides ``env.seed``)."""
    device: str = "cpu"
    """Torch device of the networks."""
    checkpoint_every_s: float = 600.0
    """Wall time between training checkpoints, s (one is always written at the end)."""
    plot_every: int = 20
    """Iterations between training-curve PNG refreshes."""
    progress_bar: bool = True
    """Show a tqdm bar with ETA over the step budget."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.anchor_decay <= 1.0:
            raise ValueError(f"train.anchor_decay must lie in [0, 1], got {self.anchor_decay}")
        if self.warm_std is not None and not self.warm_std > 0:
            raise ValueError(f"train.warm_std must be > 0, got {self.warm_std}")


def make_switch_cfg() -> TrainConfig:
    """Return the full method: skill graph + buffers + curricula."""
    return TrainConfig()


def _with_ablation(**switches: bool) -> Callable[[], TrainConfig]:
    def make() -> TrainConfig:
        return replace(make_switch_cfg(), ablation=AblationCfg(**switches))

    return make


PRESETS: dict[str, Callable[[], TrainConfig]] = {
    "base": _with_ablation(skill_graph=False, buffers=False, curricula=False),
    "base_sg": _with_ablation(skill_graph=True, buffers=False, curricula=False),
    "base_sg_b": _with_ablation(skill_graph=True, buffers=True, curricula=False),
    "switch": make_switch_cfg,
}
"""Preset name -> factory of its TrainConfig (the paper's ablation rows)."""


def with_control_rate(cfg: TrainConfig, decimation: int) -> TrainConfig:
    """Return ``cfg`` at another decimation with every rate-dependent parameter rescaled.

    The one place that does it (STYLE rule 9, BeyondMimic ``LOW_FREQ_SCALE``): gamma and lambda
    keep their horizon in seconds, the rollout keeps its length in seconds, and the action-rate
    weight keeps the cost of a given action *velocity* (a change per step grows with dt).
    The motion library must be resampled to the new rate too; the runner checks its fps.
    """
    dt = cfg.env.timestep * decimation
    k = dt / REFERENCE_DT
    ppo = replace(
        cfg.ppo,
        gamma=cfg.ppo.gamma**k,
        lam=cfg.ppo.lam**k,
        num_steps_per_env=max(1, round(cfg.ppo.num_steps_per_env / k)),
    )
    terms = dict(cfg.env.reward.terms)
    rate = terms.get("action_rate")
    if rate is not None:
        terms["action_rate"] = replace(rate, weight=rate.weight / k**2)
    reward = replace(cfg.env.reward, terms=terms)
    return replace(cfg, env=replace(cfg.env, decimation=decimation, reward=reward), ppo=ppo)


def to_primitive(obj: object) -> object:
    """Convert a config tree to JSON- and ``weights_only``-safe values (functions by name)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_primitive(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): to_primitive(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_primitive(v) for v in obj]
    if isinstance(obj, enum.Enum):
        return obj.name
    if isinstance(obj, np.ndarray | np.generic):
        return obj.tolist()
    if callable(obj):
        return f"{obj.__module__}:{obj.__qualname__}"
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    return repr(obj)


def reward_term_names(cfg: TrainConfig) -> tuple[str, ...]:
    """Return the enabled reward terms (their names are the logging keys)."""
    return tuple(n for n, t in cfg.env.reward.terms.items() if isinstance(t, RewardTerm))
