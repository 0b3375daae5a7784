"""Trajectory players: ReferenceSources that replay frame sequences (layer: reference).

A ``Trajectory`` is a sequence of target frame ids with per-step ``kappa`` and a segment
index; each segment has a planar (yaw, xy) transform so that after a cross-skill hop the next
skill continues from where the previous one left off. Buffer steps target their first
non-buffer successor (buffer-aware imitation, paper Sec. III-B).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from switch_app.reference.frame import FrameTable, ReferenceFrame, apply_planar, yaw_of


@dataclass(frozen=True)
class Trajectory:
    """One reference trajectory of L steps over S segments."""

    frames: np.ndarray
    """(L,) global frame ids of the targets (a buffer step holds its successor's id)."""
    kappa: np.ndarray
    """(L,) steps left in the buffer segment, 0 outside buffers."""
    segment: np.ndarray
    """(L,) segment index of each step."""
    yaw: np.ndarray
    """(S,) yaw of each segment's planar transform, rad."""
    xy: np.ndarray
    """(S, 2) shift of each segment's planar transform, m."""
    start: int = 0
    """Step at which playback starts (RSI)."""
    transition: int = -1
    """Step of the first cross-skill hop (first buffer or next-skill frame); -1 if none."""


def planar_align(table: FrameTable, src: int, dst: int) -> tuple[float, np.ndarray]:
    """Return (yaw, xy) that maps frame ``dst``'s root heading and xy onto frame ``src``'s."""
    yaw = float(yaw_of(table.root_quat_w[src]) - yaw_of(table.root_quat_w[dst]))
    c, s = np.cos(yaw), np.sin(yaw)
    p = table.root_pos_w[dst, :2]
    xy = table.root_pos_w[src, :2] - np.array([c * p[0] - s * p[1], s * p[0] + c * p[1]])
    return yaw, xy


def single_skill_trajectory(table: FrameTable, skill: int, start: int = 0) -> Trajectory:
    """Return the whole of ``skill`` as a trajectory starting at frame ``start``."""
    n = int(table.skill_len[skill])
    frames = table.skill_start[skill] + np.arange(n)
    return Trajectory(
        frames=frames,
        kappa=np.zeros(n, np.int64),
        segment=np.zeros(n, np.int64),
        yaw=np.zeros(1),
        xy=np.zeros((1, 2)),
        start=start,
    )


def augmented_trajectory(
    table: FrameTable, p: int, i: int, q: int, j: int, n_buffer: int, lead: int
) -> Trajectory:
    """Skill p up to frame i, ``n_buffer`` buffer steps, then skill q from frame j to its end.

    Playback starts ``lead`` steps before the hop (modified RSI, paper Sec. III-B).
    """
    src = table.frame_id(p, i)
    dst = table.frame_id(q, j)
    first = table.skill_start[p] + np.arange(i + 1)
    rest = table.skill_start[q] + np.arange(j, table.skill_len[q])
    frames = np.concatenate([first, np.full(n_buffer, dst), rest])
    kappa = np.concatenate(
        [np.zeros(i + 1, np.int64), np.arange(n_buffer, 0, -1), np.zeros(len(rest), np.int64)]
    )
    segment = np.concatenate([np.zeros(i + 1, np.int64), np.ones(n_buffer + len(rest), np.int64)])
    yaw, xy = planar_align(table, src, dst)
    return Trajectory(
        frames=frames,
        kappa=kappa,
        segment=segment,
        yaw=np.array([0.0, yaw]),
        xy=np.stack([np.zeros(2), xy]),
        start=max(0, i + 1 - lead),
        transition=i + 1,
    )


TrajectorySampler = Callable[[np.random.Generator], Trajectory]


class TrajectoryPlayer:
    """ReferenceSource over trajectories drawn from a sampler, one per env."""

    def __init__(self, table: FrameTable, sampler: TrajectorySampler, num_envs: int, seed: int = 0):
        self.table, self.sampler, self.num_envs = table, sampler, num_envs
        self.rng = np.random.default_rng(seed)
        self._trajs: list[Trajectory] = [None] * num_envs  # type: ignore[list-item]
        self.t = np.zeros(num_envs, np.int64)
        self.length = np.zeros(num_envs, np.int64)
        self._frames = np.zeros(num_envs, np.int64)
        self._kappa = np.zeros(num_envs, np.int64)
        self._yaw = np.zeros(num_envs)
        self._xy = np.zeros((num_envs, 2))
        self.reset(np.arange(num_envs))

    def reset(self, env_ids: np.ndarray) -> None:
        """Draw a new trajectory for each of ``env_ids`` and place it at its start step."""
        for e in np.asarray(env_ids):
            tr = self.sampler(self.rng)
            self._trajs[e] = tr
            self.t[e] = tr.start
            self.length[e] = len(tr.frames)
            self._refresh(int(e))

    def install(self, env_id: int, traj: Trajectory) -> None:
        """Replace one env's trajectory (used by schedulers and tests)."""
        self._trajs[env_id] = traj
        self.t[env_id] = traj.start
        self.length[env_id] = len(traj.frames)
        self._refresh(env_id)

    @classmethod
    def from_starts(cls, table: FrameTable, skill: int, starts: np.ndarray) -> TrajectoryPlayer:
        """Return a player of ``skill`` alone with env i starting on frame ``starts[i]``.

        Each reset takes the next start in turn (cycling), so a full reset gives env i its
        own start again; for benchmarks that compare the same starts across policies.
        """
        trajs = itertools.cycle([single_skill_trajectory(table, skill, int(b)) for b in starts])
        return cls(table, lambda rng: next(trajs), len(starts))

    def _target(self, e: int, steps: int = 0) -> tuple[int, int, float, np.ndarray]:
        """Return env ``e``'s (frame, kappa, yaw, xy) ``steps`` on (clamped at its last step)."""
        tr, t = self._trajs[e], min(int(self.t[e]) + steps, int(self.length[e]) - 1)
        seg = tr.segment[t]
        return tr.frames[t], tr.kappa[t], tr.yaw[seg], tr.xy[seg]

    def _refresh(self, e: int) -> None:
        self._frames[e], self._kappa[e], self._yaw[e], self._xy[e] = self._target(e)

    def step(self) -> None:
        """Advance every env by one step (clamped at its last frame)."""
        self.t += 1
        for e in range(self.num_envs):
            self._refresh(e)

    @property
    def frames(self) -> np.ndarray:
        """(N,) global frame id each env's reference shows now (a copy)."""
        return self._frames.copy()

    def current(self) -> ReferenceFrame:
        """Return the aligned targets of every env's current step."""
        ref = self.table.gather(self._frames, self._kappa)
        return apply_planar(ref, self._yaw, self._xy)

    def ahead(self, steps: int) -> ReferenceFrame:
        """Return the aligned targets ``steps`` steps on (clamped at each trajectory's end)."""
        frames, kappa = np.empty(self.num_envs, np.int64), np.empty(self.num_envs, np.int64)
        yaw, xy = np.empty(self.num_envs), np.empty((self.num_envs, 2))
        for e in range(self.num_envs):
            frames[e], kappa[e], yaw[e], xy[e] = self._target(e, steps)
        return apply_planar(self.table.gather(frames, kappa), yaw, xy)

    def before_hop(self) -> np.ndarray:
        """Return (N,) bool: the env plays a single skill (no hop yet, or none at all)."""
        hop = np.array([tr.transition for tr in self._trajs], np.int64)
        return (hop < 0) | (self.t < hop)

    def finished(self) -> np.ndarray:
        """Return (N,) bool: the env is on its trajectory's last frame."""
        return self.t >= self.length - 1

    def trajectory(self, env_id: int) -> Trajectory:
        """Return the trajectory an env is playing."""
        return self._trajs[env_id]
