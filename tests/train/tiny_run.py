"""Tiny training setups shared by the train tests: 8 envs x 8 steps on synthetic clips."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from conftest import make_synthetic_clip

from switch_app.motion.library import MotionLibrary
from switch_app.train.config import PRESETS, TrainConfig

NUM_ENVS, NUM_STEPS = 8, 8


def tiny_library() -> MotionLibrary:
    """Two 60-frame synthetic skills (arm sinusoids out of phase)."""
    return MotionLibrary("tiny", (make_synthetic_clip("a", 60), make_synthetic_clip("b", 60, 1.0)))


TINY_EDGES = np.array([[0, 30, 1, 10, 3], [1, 20, 0, 40, 0]])
"""Two cross-skill edges (p, i, q, j, n_buffer)."""


def tiny_cfg(iterations: int = 2, preset: str = "switch", **env) -> TrainConfig:
    """A preset shrunk to ``iterations`` PPO iterations of 8 envs x 8 steps, no progress bar."""
    cfg = PRESETS[preset]()
    return replace(
        cfg,
        env=replace(cfg.env, num_envs=NUM_ENVS, **env),
        ppo=replace(
            cfg.ppo,
            num_steps_per_env=NUM_STEPS,
            num_mini_batches=2,
            obs_normalization=True,  # off by default; the tests keep its code path covered
            actor_hidden_dims=(32, 32),
            critic_hidden_dims=(32, 32),
        ),
        total_steps=iterations * NUM_ENVS * NUM_STEPS,
        progress_bar=False,
        plot_every=1,
    )
