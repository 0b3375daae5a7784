"""Failure-weighted sampling of training trajectories for TrajectoryPlayer (layer: train).

With probability ``aug_prob`` a reset draws a cross-skill edge (p, i, q, j, n_buffer) and plays
the augmented trajectory skill p -> buffers -> skill q, starting a random ``lead`` steps before
the hop (the paper's modified RSI, Sec. III-B). Otherwise it plays one skill from an adaptively
sampled start frame (BeyondMimic adaptive sampling, HybridRobotics/whole_body_tracking
``MotionCommand._adaptive_sampling``): each skill is cut into bins of ``bin_s`` seconds, failures
are counted in the bin where the robot fell, the counts are smoothed by an EMA once per
iteration, a kernel pulls probability a few bins back (so episodes start *before* the hard
part), and bins are drawn from that mixed with a uniform share. Edges are weighted by their
failure *rate* (EMA of failures over EMA of tries), not the count: with counts, an edge the
policy cannot pass is drawn more the more it fails, and session 4 saw one such hop (get_up's
leaning rise -> kungfu's upright stance) take over half of all augmented episodes.
``edge_weight="learnable"`` weighs r (1 - r) instead, dropping hops failed on every try as
well as mastered ones. Session 6 trained it 5.8 M steps from the shipped policy: falls per
minute of kungfu reference fell from 30-130 to about 0, but the policy drifted all the same
(get_up from held-out real falls 56 % -> 41 % at 1.7 M -> 0 % at 4.8 M; push recovery 18 ->
13 -> 0 of 30), so the default stays r. Edges are a plain ``(E, 5)`` int array, so this
module needs no graph API; it shares only the ``skill@lo-hi`` parser with ``GraphCfg.hold``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Literal

import numpy as np

from switch_app.graph.config import parse_frame_range
from switch_app.reference.frame import FrameTable
from switch_app.reference.players import (
    Trajectory,
    augmented_trajectory,
    single_skill_trajectory,
)

EDGE_COLUMNS = ("p", "i", "q", "j", "n_buffer")
"""Edge array columns: source skill, its last frame, target skill, its first frame, buffers."""


@dataclass(frozen=True)
class SamplingCfg:
    """Start-frame bins, failure weighting and the modified-RSI window."""

    adaptive: bool = True
    """Weight start bins and edges by recent failures; False = uniform."""
    bin_s: float = 1.0
    """Width of a start-frame bin, s of motion."""
    uniform_ratio: float = 0.1
    """Share of the sampling probability spread uniformly over all bins (or edges)."""
    ema_alpha: float = 0.05
    """Weight of one iteration's failure counts in the EMA."""
    kernel_size: int = 3
    """A failure in bin b also raises bins b-1 .. b-kernel_size+1 of the same skill."""
    kernel_decay: float = 0.8
    """Weight decay per bin of that kernel."""
    lead_s: tuple[float, float] = (0.2, 1.0)
    """Range of time before the cross-skill hop at which an augmented episode starts, s."""
    edge_weight: Literal["rate", "learnable"] = "rate"
    """Edge weight from its failure rate r: ``rate`` = r, ``learnable`` = r (1 - r)."""
    bin_weight: Literal["count", "rate"] = "count"
    """Start-bin weight: ``count`` = EMA failures in the bin (BeyondMimic), ``rate`` = EMA
    failures per EMA policy step played in the bin (a hazard rate; needs ``record_steps``).
    Counts feed back on themselves: a bin drawn more fails more. Session 7 found lie_down's
    sitting phase (5-10 s) holding 75 % of the single-skill starts of the shipped run's
    sampler, and every standing skill 1-3 % each."""
    path_ratio: float = 0.0
    """Share of the edge probability spread in proportion to each edge's ``usage`` (how many
    of the scheduler's shortest paths take it, ``graph.path_usage``); 0 = off. The rest is
    the failure-weighted mix above. Uniform over 3192 edges, a hop every plan out of
    lie_down's sit takes (lie_down 245 -> get_up 494) was drawn about once per 200
    iterations."""

    skill_cap: float = 1.0
    """Most of the single-skill draws that one skill's bins may take together; the excess
    goes to the other skills, in proportion to what they had. 1: no cap. Failure counts feed
    back on themselves: at the end of session 22's v65 (builtin-roll) roll_over's bins took
    87.6 % of the single-skill starts, walk 2.2 %, get_up 3.7 %."""

    focus: tuple[str, ...] = ()
    """Frame ranges ``skill@lo-hi`` (local frames, e.g. ``dance@180-195``) that get
    ``focus_ratio`` of all resets: RSI before the transitions out of the range and starts in
    and just before it. Meant for the segments an evaluation's failed trials start from or
    were last entered at (the ``trials`` of ``switch eval``'s report.json: each one's plan and
    its scheduler ``paths``); session 37 added ``kick@0-60``, the weight shift before the lift."""
    focus_ratio: float = 0.0
    """Share of all resets drawn from ``focus`` (0: off). A focus draw picks a range
    uniformly; with the curriculum's ``aug_prob`` (when edges leave the range) it plays one
    of those edges, weighted like the other edge draws, from ``lead_s`` before the hop,
    else one skill from a start in ``[lo - lead_s[1], hi]``."""

    def __post_init__(self) -> None:
        for spec in self.focus:
            _parse_focus(spec)
        if self.focus_ratio > 0 and not self.focus:
            raise ValueError("train.sampling.focus_ratio > 0 needs train.sampling.focus ranges")
        if not 0.0 < self.skill_cap <= 1.0:
            raise ValueError(f"train.sampling.skill_cap must lie in (0, 1], got {self.skill_cap}")
        for name in ("uniform_ratio", "path_ratio", "focus_ratio"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(
                    f"train.sampling.{name} must lie in [0, 1], got {getattr(self, name)}"
                )


class AdaptiveTrajectorySampler:
    """Callable ``sampler(rng) -> Trajectory`` for TrajectoryPlayer that learns from failures."""

    def __init__(
        self,
        table: FrameTable,
        edges: np.ndarray,
        cfg: SamplingCfg,
        dt: float,
        buffers: bool = True,
        usage: np.ndarray | None = None,
    ):
        """Build the bins of ``table``'s skills; ``edges`` is (E, 5), see ``EDGE_COLUMNS``.

        ``usage`` (E,) weighs ``cfg.path_ratio`` of the edge draws (None: no path share).
        """
        self.table, self.cfg = table, cfg
        self.edges = _checked_edges(table, edges, buffers)
        self.usage = _checked_usage(usage, len(self.edges))
        self.aug_prob = 0.0
        self.lead_steps = tuple(max(1, round(s / dt)) for s in cfg.lead_s)
        per_skill = [max(1, int(np.ceil(n * dt / cfg.bin_s))) for n in table.skill_len]
        self.bins_per_skill = np.array(per_skill)
        self.bin_skill = np.repeat(np.arange(len(per_skill)), per_skill)
        self._first_bin = np.concatenate([[0], np.cumsum(per_skill)[:-1]]).astype(np.int64)
        # Bin k of a skill with n frames starts at k * (n - 1) // nb (the last frame never starts).
        last = np.maximum(1, table.skill_len - 1)
        k = np.concatenate([np.arange(n) for n in per_skill])
        nb, span = self.bins_per_skill[self.bin_skill], last[self.bin_skill]
        self.bin_lo = k * span // nb
        self.bin_hi = np.maximum((k + 1) * span // nb, self.bin_lo + 1)
        self.bin_fail = np.zeros(len(self.bin_skill))
        self.bin_steps = np.zeros(len(self.bin_skill))
        self._frame_bin = np.concatenate(
            [[self.bin_of(s, f) for f in range(int(n))] for s, n in enumerate(table.skill_len)]
        ).astype(np.int64)
        self.edge_fail = np.zeros(len(self.edges))
        self.edge_tries = np.zeros(len(self.edges))
        self._bin_new = np.zeros_like(self.bin_fail)
        self._bin_steps_new = np.zeros_like(self.bin_fail)
        self._edge_new = np.zeros_like(self.edge_fail)
        self._edge_tries_new = np.zeros_like(self.edge_fail)
        self._edge_of = {self._hop(e): k for k, e in enumerate(self.edges)}
        self.focus = _resolve_focus(table, self.edges, cfg.focus)
        """Per ``cfg.focus`` range: (skill, lo, hi, ids of the edges leaving it)."""
        self._update_probs()

    # --- sampling ----------------------------------------------------------------------------
    def __call__(self, rng: np.random.Generator) -> Trajectory:
        """Draw one trajectory: augmented with probability ``aug_prob``, else single-skill.

        With probability ``cfg.focus_ratio`` the draw comes from a focus range instead.
        """
        if self.cfg.focus_ratio > 0 and rng.random() < self.cfg.focus_ratio:
            return self._focus_draw(rng)
        if len(self.edges) and rng.random() < self.aug_prob:
            return self._edge_draw(rng)
        b = int(rng.choice(len(self.bin_skill), p=self.bin_probs))
        start = int(rng.integers(self.bin_lo[b], self.bin_hi[b]))
        return single_skill_trajectory(self.table, int(self.bin_skill[b]), start)

    def _edge_draw(self, rng: np.random.Generator, among: np.ndarray | None = None) -> Trajectory:
        """Play one edge (of ``among``, None: all), weighted by ``edge_probs``, from its lead."""
        if among is None:
            k = int(rng.choice(len(self.edges), p=self.edge_probs))
        else:  # a subset's probabilities may all be 0 (uniform_ratio 0): then uniform
            w = self.edge_probs[among]
            total = w.sum()
            k = int(among[rng.choice(len(among), p=w / total)] if total > 0 else rng.choice(among))
        self._edge_tries_new[k] += 1
        p, i, q, j, n = (int(v) for v in self.edges[k])
        lead = int(rng.integers(self.lead_steps[0], self.lead_steps[1] + 1))
        return augmented_trajectory(self.table, p, i, q, j, n, lead)

    def _focus_draw(self, rng: np.random.Generator) -> Trajectory:
        """Draw from one focus range: an edge out of it, or one skill from just before it."""
        skill, lo, hi, out = self.focus[int(rng.integers(len(self.focus)))]
        if len(out) and rng.random() < self.aug_prob:
            return self._edge_draw(rng, out)
        start = int(rng.integers(max(0, lo - self.lead_steps[1]), hi + 1))
        return single_skill_trajectory(self.table, skill, start)

    def bin_of(self, skill: int, local_frame: int) -> int:
        """Return the global bin id holding a local frame of ``skill``."""
        first = int(self._first_bin[skill])
        lo = self.bin_lo[first : first + int(self.bins_per_skill[skill])]
        return first + max(0, int(np.searchsorted(lo, local_frame, side="right")) - 1)

    def _hop(self, edge: np.ndarray) -> tuple[int, int]:
        p, i, q, j = (int(v) for v in edge[:4])
        return self.table.frame_id(p, i), self.table.frame_id(q, j)

    # --- feedback ----------------------------------------------------------------------------
    def record_failure(self, traj: Trajectory, step: int) -> None:
        """Count a failure at ``step`` of ``traj``: after a hop it is the edge's, else the bin's."""
        step = min(int(step), len(traj.frames) - 1)
        if traj.transition >= 0 and step >= traj.transition:
            hop = (int(traj.frames[traj.transition - 1]), int(traj.frames[traj.transition]))
            k = self._edge_of.get(hop)
            if k is not None:
                self._edge_new[k] += 1
            return
        g = int(traj.frames[step])
        s = int(self.table.skill_of[g])
        self._bin_new[self.bin_of(s, g - int(self.table.skill_start[s]))] += 1

    def record_steps(self, frames: np.ndarray) -> None:
        """Count one policy step played at each of ``frames`` (global frame ids).

        Pass single-skill play only (before any hop), where ``record_failure`` charges the
        bins; ``bin_weight="rate"`` divides the bins' failures by these steps.
        """
        self._bin_steps_new += np.bincount(
            self._frame_bin[np.asarray(frames, np.int64)], minlength=len(self._bin_steps_new)
        )

    def update(self) -> None:
        """Fold this iteration's failure counts into the EMA and refresh the probabilities."""
        a = self.cfg.ema_alpha
        self.bin_fail = (1 - a) * self.bin_fail + a * self._bin_new
        self.bin_steps = (1 - a) * self.bin_steps + a * self._bin_steps_new
        self._bin_steps_new[:] = 0
        self.edge_fail = (1 - a) * self.edge_fail + a * self._edge_new
        self.edge_tries = (1 - a) * self.edge_tries + a * self._edge_tries_new
        self._bin_new[:] = 0
        self._edge_new[:] = 0
        self._edge_tries_new[:] = 0
        self._update_probs()

    def _update_probs(self) -> None:
        on = self.cfg.adaptive
        self.bin_probs = _mix(
            self._smoothed_bin_fail() if on else None, len(self.bin_fail), self.cfg
        )
        if self.cfg.skill_cap < 1.0:
            self.bin_probs = _capped(self.bin_probs, self.bin_skill, self.cfg.skill_cap)
        self.edge_probs = _mix(self.edge_weights() if on else None, len(self.edges), self.cfg)
        r = self.cfg.path_ratio
        if r > 0 and self.usage is not None and self.usage.sum() > 0:
            self.edge_probs = (1 - r) * self.edge_probs + r * self.usage / self.usage.sum()

    def edge_weights(self) -> np.ndarray:
        """(E,) unnormalised edge weights from the failure rate, per ``cfg.edge_weight``."""
        rate = self.edge_fail_rate()
        return rate if self.cfg.edge_weight == "rate" else rate * (1.0 - rate)

    def edge_fail_rate(self) -> np.ndarray:
        """(E,) EMA failures per EMA try of each edge, in [0, 1] (0 for edges not yet tried)."""
        rate = self.edge_fail / np.maximum(self.edge_tries, 1e-9)
        return np.clip(np.where(self.edge_tries > 0, rate, 0.0), 0.0, 1.0)

    def bin_weights(self) -> np.ndarray:
        """(B,) unsmoothed bin weights: failures, or failures per step (``cfg.bin_weight``)."""
        if self.cfg.bin_weight == "count":
            return self.bin_fail
        rate = self.bin_fail / np.maximum(self.bin_steps, 1e-9)
        return np.where(self.bin_steps > 0, rate, 0.0)

    def _smoothed_bin_fail(self) -> np.ndarray:
        """Apply the look-back kernel within each skill: w[b] = sum_k decay^k weight[b + k]."""
        out = np.zeros_like(self.bin_fail)
        weights = self.bin_weights()
        start = 0
        for nb in self.bins_per_skill:
            f = weights[start : start + nb]
            for k in range(min(self.cfg.kernel_size, nb)):
                out[start : start + nb - k] += self.cfg.kernel_decay**k * f[k:]
            start += nb
        return out

    # --- state (checkpoints) -----------------------------------------------------------------
    def state_dict(self) -> dict:
        """Return the EMA failure, step and try counts (numpy arrays)."""
        return {
            "bin_fail": self.bin_fail.copy(),
            "bin_steps": self.bin_steps.copy(),
            "edge_fail": self.edge_fail.copy(),
            "edge_tries": self.edge_tries.copy(),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore EMA failure counts saved by ``state_dict`` (shapes must match)."""
        if "edge_tries" not in state:  # saved before tries were counted: one per failing edge
            state = {**state, "edge_tries": np.asarray(state["edge_fail"]) > 0}
        if "bin_steps" not in state:  # saved before steps were counted: none yet
            state = {**state, "bin_steps": np.zeros_like(self.bin_steps)}
        for key in ("bin_fail", "bin_steps", "edge_fail", "edge_tries"):
            v = np.asarray(state[key], dtype=np.float64)
            if v.shape != getattr(self, key).shape:
                raise ValueError(
                    f"sampler state '{key}' has shape {v.shape}, expected "
                    f"{getattr(self, key).shape} (different library or edges)"
                )
            setattr(self, key, v)
        self._update_probs()


def _mix(weights: np.ndarray | None, n: int, cfg: SamplingCfg) -> np.ndarray:
    """Return (n,) probabilities: failures normalised, mixed with ``uniform_ratio`` uniform."""
    if n == 0:
        return np.zeros(0)
    uniform = np.full(n, 1.0 / n)
    if weights is None or weights.sum() <= 0:
        return uniform
    return (1 - cfg.uniform_ratio) * weights / weights.sum() + cfg.uniform_ratio * uniform


def _checked_usage(usage: np.ndarray | None, n_edges: int) -> np.ndarray | None:
    """Validate an (E,) non-negative edge usage array (or pass None through)."""
    if usage is None:
        return None
    u = np.asarray(usage, dtype=np.float64)
    want = f"edge usage must be {n_edges} finite non-negative numbers (one per edge)"
    if u.shape != (n_edges,):
        raise ValueError(f"{want}; got shape {u.shape}")
    bad = np.flatnonzero(~np.isfinite(u) | (u < 0))
    if len(bad):
        raise ValueError(f"{want}; edge {bad[0]} has {u[bad[0]]} ({len(bad)} such edges)")
    return u


def _parse_focus(spec: str) -> tuple[str, int, int]:
    """Return (skill, lo, hi) of a focus range ``skill@lo-hi``; refuse any other form."""
    return parse_frame_range(spec, "train.sampling.focus")


def _resolve_focus(
    table: FrameTable, edges: np.ndarray, focus: tuple[str, ...]
) -> list[tuple[int, int, int, np.ndarray]]:
    """Return (skill, lo, hi, edge ids leaving [lo, hi]) per focus range; refuse bad ones."""
    names = list(table.library.skill_names)
    out = []
    for spec in focus:
        name, lo, hi = _parse_focus(spec)
        if name not in names:
            raise ValueError(
                f"train.sampling.focus: {spec!r} names skill '{name}', which library "
                f"'{table.library.name}' does not have (skills: {', '.join(names)})"
            )
        s = names.index(name)
        last = int(table.skill_len[s]) - 2
        if lo > last:
            raise ValueError(
                f"train.sampling.focus: {spec!r} starts past '{name}''s last start "
                f"frame {last} ({table.skill_len[s]} frames)"
            )
        hi = min(hi, last)
        ids = np.flatnonzero((edges[:, 0] == s) & (edges[:, 1] >= lo) & (edges[:, 1] <= hi))
        out.append((s, lo, hi, ids))
    return out


def _checked_edges(table: FrameTable, edges: np.ndarray, buffers: bool) -> np.ndarray:
    """Validate an (E, 5) edge array against the table; zero the buffers when they are off."""
    e = np.asarray(edges, dtype=np.int64).reshape(-1, len(EDGE_COLUMNS)).copy()
    n_skills = len(table.skill_len)
    for row in e:
        p, i, q, j, n = (int(v) for v in row)
        ok = 0 <= p < n_skills and 0 <= q < n_skills and n >= 0
        ok = ok and 0 <= i < table.skill_len[p] and 0 <= j < table.skill_len[q]
        if not ok:
            raise ValueError(
                f"edge {row.tolist()} ({', '.join(EDGE_COLUMNS)}) is out of range "
                f"for a library of skill lengths {table.skill_len.tolist()}"
            )
    if not buffers:
        e[:, 4] = 0
    return e


def nearest_pose_edges(
    table: FrameTable,
    per_pair: int = 4,
    joint_speed: float = 2.0,
    dt: float = 0.02,
    max_buffer: int = 25,
    seed: int = 0,
) -> np.ndarray:
    """Return simple edges (E, 5) without a skill graph (tests, quick experiments).

    For every ordered pair of skills, ``per_pair`` random source frames i are matched to the
    target frame j with the closest joint pose; buffers cover the largest joint gap at
    ``joint_speed`` rad/s.
    """
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(len(table.skill_len)):
        for q in range(len(table.skill_len)):
            if p == q:
                continue
            qj = table.joint_pos[table.skill_start[q] : table.skill_start[q] + table.skill_len[q]]
            for i in rng.integers(0, max(1, table.skill_len[p] - 1), per_pair):
                gap = np.abs(qj[:-1] - table.joint_pos[table.frame_id(p, int(i))]).max(-1)
                j = int(np.argmin(gap))
                n = min(max_buffer, int(np.ceil(gap[j] / (joint_speed * dt))))
                rows.append((p, int(i), q, j, n))
    return np.array(rows, dtype=np.int64).reshape(-1, len(EDGE_COLUMNS))


def edges_from_graph(graph) -> np.ndarray:
    """Return a SkillGraph's transitions as an (E, 5) edge array (``EDGE_COLUMNS``).

    Duck-typed on ``trans_src``/``trans_dst`` (flat frame ids, skills in library order, as in
    FrameTable), ``trans_num_buffers``, ``frame_skill`` and ``frame_index``.
    """
    s, d = np.asarray(graph.trans_src), np.asarray(graph.trans_dst)
    fs, fi = np.asarray(graph.frame_skill), np.asarray(graph.frame_index)
    cols = (fs[s], fi[s], fs[d], fi[d], np.asarray(graph.trans_num_buffers))
    return np.stack(cols, axis=1).astype(np.int64).reshape(-1, len(EDGE_COLUMNS))


def edges_hash(edges: np.ndarray) -> str:
    """Return the identity of a training edge set: ``edges-`` + sha256 of its int64 rows.

    This, not the skill graph's cache key, is the run's ``graph_hash``: the key also covers
    deployment-only settings (``switch_penalty``, ``hop_distance_weight``, the ``hop_height_*``
    and ``hop_vz_*`` root costs, ``count_buffer_steps``), which the policy never sees, and a
    change to one of them must not stop a run from resuming.
    """
    rows = np.ascontiguousarray(edges, dtype=np.int64)
    return "edges-" + hashlib.sha256(rows.tobytes()).hexdigest()


def _capped(probs: np.ndarray, group: np.ndarray, cap: float) -> np.ndarray:
    """Return ``probs`` (summing to 1) with each group's total at most ``cap``.

    Water-filling: groups over the cap are held at it, the rest share what is left in
    proportion to their mass, until none is over. With fewer than 1 / cap groups the cap is
    raised to 1 / (number of groups).
    """
    n = int(group.max()) + 1
    cap = max(cap, 1.0 / n)
    mass = np.bincount(group, weights=probs, minlength=n)
    held = np.zeros(n, bool)
    target = mass.copy()
    for _ in range(n):
        free = ~held
        left = 1.0 - cap * held.sum()
        target[held] = cap
        target[free] = mass[free] * left / max(mass[free].sum(), 1e-300)
        over = free & (target > cap + 1e-12)
        if not over.any():
            break
        held |= over
    scale = np.divide(target, mass, out=np.zeros(n), where=mass > 0)
    out = probs * scale[group]
    return out / out.sum()
