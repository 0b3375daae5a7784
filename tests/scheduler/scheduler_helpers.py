"""Scripted robot states for the scheduler tests and benchmark (not a conftest: the shared
tests/conftest.py is imported as ``conftest`` by other test folders)."""

from __future__ import annotations

import functools
import math

import numpy as np

from switch_app.graph import GraphCfg, StateFeaturizer, build_graph
from switch_app.motion.builtin import builtin_library
from switch_app.reference.frame import FrameTable, ReferenceFrame, apply_planar
from switch_app.robot import g1
from switch_app.scheduler import OnlineScheduler, SchedulerCfg


@functools.cache
def builtin_setup(name: str = "builtin"):
    """Return (graph, table, featurizer) of a built-in library, built once per process."""
    lib = builtin_library(name)
    graph = build_graph(lib, GraphCfg())
    return graph, FrameTable(lib), StateFeaturizer(g1.load_model(), graph.cfg)


def make_scheduler(motions: str = "builtin", **cfg) -> OnlineScheduler:
    """Return a fresh scheduler on a built-in library's graph with SchedulerCfg overrides."""
    graph, table, feat = builtin_setup(motions)
    return OnlineScheduler(graph, table, feat, SchedulerCfg(**cfg))


def state_of(ref: ReferenceFrame) -> tuple[np.ndarray, np.ndarray]:
    """Return (qpos (36,), qvel (35,)) of a robot exactly on a (1,) reference frame."""
    qpos = np.concatenate([ref.root_pos_w[0], ref.root_quat_w[0], ref.joint_pos[0]])
    qvel = np.concatenate([ref.body_lin_vel_w[0, 0], ref.body_ang_vel_w[0, 0], ref.joint_vel[0]])
    return qpos.astype(np.float64), qvel.astype(np.float64)


def last_frame(skill: str) -> int:
    """Index of a built-in skill's last frame (clip lengths change when it is re-authored)."""
    return builtin_setup()[1].library[skill].num_frames - 1


def cmd_target(skill: str, tau: float = SchedulerCfg().tau) -> str:
    """Key of T_cmd for a commanded built-in skill: its first ceil(tau * T) frames."""
    n = builtin_setup()[1].library[skill].num_frames
    return f"{skill}[0:{math.ceil(tau * n)}]"


def frame_state(
    skill: str,
    frame: int,
    yaw: float = 0.0,
    xy=(0.0, 0.0),
    still: bool = False,
    motions: str = "builtin",
) -> tuple[np.ndarray, np.ndarray]:
    """Return the robot state of a library frame, moved by yaw / xy (velocities 0 if still)."""
    graph, table, _ = builtin_setup(motions)
    ref = table.gather(np.array([graph.frame_node(skill, frame)]))
    qpos, qvel = state_of(apply_planar(ref, np.array([yaw]), np.array([xy], np.float64)))
    return qpos, np.zeros_like(qvel) if still else qvel


def noisy(state, rng: np.random.Generator, q: float = 0.01, qd: float = 0.05):
    """Return a state with Gaussian joint-position (rad) and joint-velocity (rad/s) noise."""
    qpos, qvel = state[0].copy(), state[1].copy()
    qpos[7:] += rng.normal(0.0, q, 29)
    qvel[6:] += rng.normal(0.0, qd, 29)
    return qpos, qvel


class Clock:
    """Drive a scheduler at 50 Hz: observe(state) then step(), collecting events."""

    def __init__(self, sched: OnlineScheduler, dt: float = 0.02) -> None:
        self.sched, self.dt, self.t, self.events = sched, dt, 0.0, []

    def tick(self, state=None) -> None:
        """One tick; the robot is exactly on the current reference unless a state is given."""
        qpos, qvel = state_of(self.sched.current()) if state is None else state
        self.sched.observe(qpos, qvel, self.t)
        self.sched.step()
        self.t += self.dt
        self.events += self.sched.drain_events()

    def run(self, n: int, state=None) -> None:
        for _ in range(n):
            self.tick(state)

    def types(self) -> list[str]:
        return [e["type"] for e in self.events]

    def of(self, kind: str) -> list[dict]:
        return [e for e in self.events if e["type"] == kind]
