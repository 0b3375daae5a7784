"""Shared tiny fixtures."""

from __future__ import annotations

import numpy as np
import pytest

from switch_app import paths
from switch_app.motion.clip import MotionClip
from switch_app.motion.kinematics import clip_from_qpos
from switch_app.robot import g1

TINY_EVAL_ARGS = [
    "--trial.settle-s", "0.1",
    "--trial.hold-s", "0.2",
    "--trial.timeout-s", "0.6",
    "--trial.max-timeout-s", "0.6",
    "--workers", "1",
]  # fmt: skip
"""``switch eval`` flags for short trials (0.6 s), for tests that run the real CLI."""


def _requires_shared_motions() -> None:
    if not paths.SHARED_MOTIONS_DIR.exists():
        pytest.skip(
            f"real G1 clips not found at {paths.SHARED_MOTIONS_DIR} "
            "(they live in ../shared/motions beside the clone; a user's fresh clone has none)"
        )


@pytest.fixture
def shared_motions():
    """Path to ../shared/motions, or skip with a clear reason when it is absent."""
    _requires_shared_motions()
    return paths.SHARED_MOTIONS_DIR


@pytest.fixture(scope="session")
def model():
    return g1.load_model()


def make_synthetic_clip(
    name: str = "synthetic", frames: int = 20, phase: float = 0.0
) -> MotionClip:
    """A 20-frame clip: default pose with a slow sinusoid on the arms, standing on the floor."""
    q0 = g1.default_qpos()
    t = np.arange(frames) / 50.0
    jp = np.tile(q0[7:], (frames, 1))
    jp[:, 15] += 0.3 * np.sin(2 * np.pi * 0.5 * t + phase)  # left shoulder pitch
    jp[:, 22] += 0.3 * np.sin(2 * np.pi * 0.5 * t + phase)  # right shoulder pitch
    root = np.tile(q0[:3], (frames, 1))
    quat = np.tile(q0[3:7], (frames, 1))
    return clip_from_qpos(name, 50.0, root, quat, jp)


def make_synthetic_env(num_envs: int, frames: int = 100, **cfg):
    """A TrackingEnv whose every env replays one synthetic clip from frame 0 (close it).

    ``cfg``: EnvCfg fields to override.
    """
    from switch_app.motion.library import MotionLibrary
    from switch_app.reference.frame import FrameTable
    from switch_app.reference.players import TrajectoryPlayer, single_skill_trajectory
    from switch_app.sim.env import EnvCfg, TrackingEnv

    table = FrameTable(MotionLibrary("t", (make_synthetic_clip("a", frames),)))
    player = TrajectoryPlayer(table, lambda rng: single_skill_trajectory(table, 0, 0), num_envs)
    return TrackingEnv(EnvCfg(num_envs=num_envs, **cfg), player)


def make_large_graph(num_frames: int = 100_000, num_edges: int = 40_000, num_skills: int = 8):
    """A random graph of that size (seeded): hops between skills, half of them with a buffer.

    For the graph view's scale test and ``benchmarks/bench_app.py``, which times it.
    """
    from switch_app.graph import GraphCfg, make_graph

    rng = np.random.default_rng(0)
    length = num_frames // num_skills
    total = length * num_skills
    src = rng.choice(total, num_edges, replace=False)
    dst = (src + length * rng.integers(1, num_skills, num_edges)) % total
    return make_graph(
        tuple(f"s{i}" for i in range(num_skills)), [length] * num_skills, None, src, dst,
        rng.uniform(0, 5, num_edges), cfg=GraphCfg(), num_buffers=rng.integers(0, 2, num_edges),
    )  # fmt: skip


@pytest.fixture
def synthetic_clip() -> MotionClip:
    return make_synthetic_clip()
