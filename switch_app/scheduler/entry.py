"""Entry check: candidate frames of a robot state and the paper's A / B rule (layer: scheduler).

Candidates are the entry index's top-k frames plus two that top-k can miss when many frames
tie (every standing skill starts and ends in the same default pose): the frame being tracked
(continuing costs no jump) and the nearest frame of the target set (the robot may already be
in T's region of attraction). Only *eligible* frames count: those whose root height is within
``GraphCfg.max_root_height_gap`` of the robot's, the gate the graph puts on its own hops (d
weighs 1 m of height like 1 rad of one joint, so a lying robot is only ~15 from standing
frames, and with V* = 0 on T the score J would pick a standing frame; no buffer bridges that,
a get-up skill must). With sim the nearest candidate's distance (paper Sec. III-C, Problem A):

- sim >= limit (B, or the recovery limit): no safe entry, defer and e-stop;
- sim <= A: attach directly, among the candidates within A only: Graph-Search takes the
  lowest J there; NN prefers a target frame, then the tracked frame, then the nearest;
- otherwise: hand the candidates below the limit to the planner (J for Graph-Search,
  nearest for NN).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from switch_app.graph.entry import Candidates, EntryIndex
from switch_app.graph.features import feature_distance
from switch_app.graph.planners import TargetSet


@dataclass(frozen=True)
class EntryDecision:
    """Outcome of the entry check."""

    kind: str
    """``attach`` (sim <= A), ``plan`` (A < sim < limit) or ``estop`` (sim >= limit)."""
    candidates: Candidates
    """Candidates handed to the planner, nearest first (all of them for ``estop``)."""
    similarity: float
    """sim: the nearest candidate's distance (d units)."""


def gather_candidates(
    index: EntryIndex,
    x: np.ndarray,
    k: int,
    current: int,
    target: TargetSet,
    eligible: np.ndarray | None = None,
    weights: np.ndarray | None = None,
) -> Candidates:
    """Return top-k eligible frames for features x (D,), plus the tracked frame and T's nearest.

    T's nearest frame is the nearest by ``weights``, the distance every candidate is judged by.

    Args:
        index: entry index over the graph's frame features (F, D).
        x: robot state features (D,).
        k: frames taken from the index (among the eligible ones).
        current: the frame node being tracked, or -1 when there is none.
        target: the target set T.
        eligible: (F,) bool frames allowed as entries (None: all).
        weights: (D,) per-feature weights of the distance the candidates are judged by
            (None: the paper's d, all ones). The index retrieves by d; the gathered
            candidates are then re-measured with these weights, so the entry check uses the
            same distance as the scheduler's tracking measure ``sim``.

    """
    feats, x32 = index.features, x.astype(np.float32)
    top = index.query(x, k if eligible is None else 4 * k)
    nodes, dist = top.nodes, top.distance
    if eligible is not None:
        keep = eligible[nodes]
        nodes, dist = nodes[keep][:k], dist[keep][:k]
        if len(nodes) < k and eligible.any():  # the gates hid the nearest: search them all
            every = index.query(x, len(feats), exact=True)
            keep = eligible[every.nodes]
            nodes, dist = every.nodes[keep][:k], every.distance[keep][:k]
    t_nodes = target.nodes if eligible is None else target.nodes[eligible[target.nodes]]
    extra = []
    if len(t_nodes):  # T's nearest by the same distance the candidates are judged by
        t_dist = feature_distance(feats[t_nodes], x32, weights)
        extra.append(int(t_nodes[int(np.argmin(t_dist))]))
    if current >= 0 and (eligible is None or eligible[current]):
        extra.append(int(current))
    have = set(nodes.tolist())
    ex = np.array([n for n in dict.fromkeys(extra) if n not in have], np.int64)
    if len(ex):
        nodes = np.concatenate([nodes, ex])
        dist = np.concatenate([dist, np.abs(feats[ex] - x32).sum(axis=1, dtype=np.float64)])
    if weights is not None:
        dist = feature_distance(feats[nodes], x, weights)
    order = np.lexsort((nodes, dist))
    return Candidates(nodes[order], dist[order])


def select_entry(
    candidates: Candidates,
    A: float,
    limit: float,
    planner: str,
    current: int,
    target: TargetSet,
) -> EntryDecision:
    """Apply the A / B entry check to candidates (sorted nearest first; may be empty)."""
    sim = float(candidates.distance[0]) if len(candidates.nodes) else np.inf
    if sim >= limit:
        return EntryDecision("estop", candidates, sim)
    if sim > A:
        safe = candidates.distance < limit
        return EntryDecision(
            "plan", Candidates(candidates.nodes[safe], candidates.distance[safe]), sim
        )
    within = candidates.distance <= A
    nodes, dist = candidates.nodes[within], candidates.distance[within]
    if planner != "nn":
        return EntryDecision("attach", Candidates(nodes, dist), sim)
    in_t = target.contains(nodes)
    if np.any(in_t):
        i = int(np.flatnonzero(in_t)[0])
    elif current in nodes:
        i = int(np.flatnonzero(nodes == current)[0])
    else:
        i = 0
    return EntryDecision("attach", Candidates.single(int(nodes[i]), float(dist[i])), sim)
