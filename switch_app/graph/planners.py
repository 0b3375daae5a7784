"""Planners on the skill graph: Graph-Search (V*, NextHop) and Nearest-Neighbour (layer: graph).

Interface (paper Sec. "Shared Graph Model and Planner Interface"): every planner implements
``plan(graph, T, x, candidates) -> Plan(entry, path)``; ``PLANNERS`` maps "graph" / "nn" to
factories. Graph-Search runs one reverse multi-source Dijkstra from the target set T
(``scipy.sparse.csgraph.dijkstra`` on the transposed cost matrix, ``min_only=True``) giving
V*(v) and NextHop(v) for every node, cached per target set; a plan is then an argmin of
J(v) = lambda_cost c(x, v) + V*(v) over the candidates plus pointer chasing. Paths are returned
as segments of consecutive node ids (a run of one skill's frames or one buffer chain), found by
jumping to precomputed run ends, so a plan costs O(number of segments), not O(path length).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from scipy.sparse.csgraph import dijkstra

from switch_app.graph.entry import Candidates, EntryIndex
from switch_app.graph.skill_graph import SkillGraph


@dataclass(frozen=True)
class PlannerCfg:
    """Planner and entry-selection settings (deployment only; not part of the graph key)."""

    target_fraction: float = 0.1
    """tau: the target set of a commanded skill is its first tau fraction of frames (>= 1)."""
    cost_weight: float = 1.0
    """lambda_cost: weight of the entry distance c(x, v) in J(v) (per d unit)."""
    top_k: int = 8
    """Entry candidates evaluated per plan."""
    index_dims: int = 8
    """Principal components of the entry kd-tree (see entry.py)."""
    index_candidates: int = 256
    """Frames the kd-tree retrieves before the exact L1 re-rank."""
    index_exact_below: int = 4096
    """Graphs with at most this many frames are searched exactly (brute force)."""
    max_segments: int = 16
    """Segments a returned path is cut to (the rest follows from the next replan)."""
    nn_lookahead: int = 50
    """NN planner: frames ahead in the current skill searched for a hop (50 = 1 s at 50 fps)."""
    nn_first_hops: int = 16
    """NN planner: cheapest first hops tried for a two-hop plan when no hop reaches T."""
    value_cache_size: int = 16
    """Graph-Search: target sets whose (V*, NextHop) are kept."""


@dataclass(frozen=True)
class TargetSet:
    """A set of frame nodes to reach (a commanded skill's prefix)."""

    nodes: np.ndarray
    """(n,) int64 sorted frame node ids."""
    key: str
    """Name used to cache values, e.g. ``walk[0:12]``."""

    def contains(self, nodes: np.ndarray | int) -> np.ndarray:
        """Return whether each node is in the set (bool, shape of ``nodes``)."""
        nodes = np.asarray(nodes, np.int64)
        i = np.clip(np.searchsorted(self.nodes, nodes), 0, len(self.nodes) - 1)
        return self.nodes[i] == nodes


def make_entry_index(graph: SkillGraph, cfg: PlannerCfg = PlannerCfg()) -> EntryIndex:
    """Return the entry index over a graph's frames with the cfg's index settings."""
    return EntryIndex(graph.features, cfg.index_dims, cfg.index_candidates, cfg.index_exact_below)


def target_prefix(graph: SkillGraph, skill: int | str, fraction: float) -> TargetSet:
    """Return the first ceil(fraction * T) frames (at least 1) of a skill as a target set."""
    k = graph.skill_index(skill) if isinstance(skill, str) else skill
    n = max(1, math.ceil(fraction * graph.skill_length(k)))
    lo = int(graph.skill_offsets[k])
    return TargetSet(np.arange(lo, lo + n, dtype=np.int64), f"{graph.skill_names[k]}[0:{n}]")


@dataclass(frozen=True)
class ValueTable:
    """Shortest-path-to-set values of one target set."""

    v_star: np.ndarray
    """(N_nodes,) float64 V*(v): minimal deployment cost from v to T (inf: unreachable)."""
    next_hop: np.ndarray
    """(N_nodes,) int64 NextHop(v) on a shortest path (-1 on T and where unreachable)."""
    run_end: np.ndarray
    """(N_nodes,) int64 last node of the run of +1 next hops that starts at v."""


def compute_values(graph: SkillGraph, target: TargetSet) -> ValueTable:
    """Run reverse multi-source Dijkstra from T; return V*, NextHop and run ends."""
    dist, pred, _ = dijkstra(
        graph.reverse_cost_matrix,
        directed=True,
        indices=target.nodes,
        min_only=True,
        return_predecessors=True,
    )
    # On the reversed graph the predecessor of v is v's successor toward T in the original.
    nxt = np.where(pred < 0, -1, pred).astype(np.int64)
    ids = np.arange(graph.num_nodes)
    cont = (nxt == ids + 1) & ~graph.run_break
    stops = np.flatnonzero(~cont)
    return ValueTable(dist, nxt, stops[np.searchsorted(stops, ids)])


@dataclass(frozen=True)
class Segment:
    """A run of consecutive node ids on a path: frames of one skill or one buffer chain."""

    kind: str
    """``skill`` or ``buffer``."""
    first_node: int
    """First node id (inclusive)."""
    last_node: int
    """Last node id (inclusive)."""

    @property
    def length(self) -> int:
        """Number of nodes (steps) in the segment."""
        return self.last_node - self.first_node + 1


@dataclass(frozen=True)
class PlannedPath:
    """A path from an entry node toward T as segments, plus its cost."""

    segments: tuple[Segment, ...]
    """Segments in order; the path's nodes are their ranges concatenated."""
    transitions: tuple[int, ...]
    """Cross-skill transitions taken, in order (ids into the graph's transition table)."""
    cost: float
    """Deployment cost from the entry to T (V*(entry) for Graph-Search; inf if unreached)."""
    reached: bool
    """Whether the path ends in T."""
    truncated: bool = False
    """Whether ``max_segments`` cut the path before T."""

    def nodes(self) -> np.ndarray:
        """Return the path's node ids (L,) int64."""
        return np.concatenate([np.arange(s.first_node, s.last_node + 1) for s in self.segments])


class Plan(NamedTuple):
    """What a planner returns: the entry node and the path from it."""

    entry: int
    path: PlannedPath


class Planner(Protocol):
    """Planner contract: ``plan(graph, T, x, candidates) -> Plan(entry, path)``.

    ``x`` is the robot state's (D,) feature vector; ``candidates`` are its nearest frames with
    their distances c(x, v) (see :class:`EntryIndex`).
    """

    name: str

    def plan(
        self, graph: SkillGraph, target: TargetSet, x: np.ndarray | None, candidates: Candidates
    ) -> Plan: ...


def _segment(graph: SkillGraph, first: int, last: int) -> Segment:
    return Segment("skill" if first < graph.num_frames else "buffer", int(first), int(last))


def find_transition(graph: SkillGraph, src: int, dst: int) -> int:
    """Return the id of the transition src -> dst (frame nodes), or -1 if there is none."""
    lo, hi = np.searchsorted(graph.trans_src, [src, src + 1])
    hit = np.flatnonzero(graph.trans_dst[lo:hi] == dst)
    return int(lo + hit[0]) if len(hit) else -1


def reconstruct_path(
    graph: SkillGraph, values: ValueTable, entry: int, max_segments: int = 16
) -> PlannedPath:
    """Follow NextHop from ``entry`` run by run (pointer chasing), up to ``max_segments``."""
    cost = float(values.v_star[entry])
    if not np.isfinite(cost):  # T unreachable: follow the entry's skill to its end
        end = (
            int(graph.skill_offsets[graph.frame_skill[entry] + 1]) - 1
            if entry < graph.num_frames
            else entry
        )
        return PlannedPath((_segment(graph, entry, end),), (), cost, False)
    segs: list[Segment] = []
    trans: list[int] = []
    node = int(entry)
    while True:
        end = int(values.run_end[node])
        segs.append(_segment(graph, node, end))
        nxt = int(values.next_hop[end])
        if nxt < 0 or len(segs) >= max_segments:
            break
        if nxt >= graph.num_frames:
            trans.append(int(graph.buffer_transition[nxt - graph.num_frames]))
        elif end < graph.num_frames:  # frame -> frame of another skill: a hop without buffers
            trans.append(find_transition(graph, end, nxt))
        node = nxt
    reached = values.next_hop[end] < 0  # -1 only on T once V*(entry) is finite
    truncated = not reached
    return PlannedPath(tuple(segs), tuple(trans), cost, bool(reached), bool(truncated))


def commandable_skills(graph: SkillGraph, fraction: float, start: int | str) -> tuple[str, ...]:
    """Skills whose target prefix (``target_prefix``) some path reaches from ``start``'s frames.

    The others have no path from the robot's home skill: a command for one is planned again and
    again without reaching it. roll_over is one (it starts face down, and no edge crosses from
    lying on the back to lying on the front); recoveries enter it by state, not by path.
    """
    k = graph.skill_index(start) if isinstance(start, str) else start
    lo, hi = int(graph.skill_offsets[k]), int(graph.skill_offsets[k + 1])
    dist = dijkstra(graph.cost_matrix, directed=True, indices=np.arange(lo, hi), min_only=True)
    return tuple(
        name
        for i, name in enumerate(graph.skill_names)
        if np.isfinite(dist[target_prefix(graph, i, fraction).nodes]).any()
    )


def path_usage(graph: SkillGraph, fraction: float = 0.1, max_segments: int = 64) -> np.ndarray:
    """Return (M,) how many (start frame, commanded skill) shortest paths take each transition.

    Every frame of every skill is a start and every other skill a command (its first
    ``fraction`` of frames the target set, as the scheduler plans); a transition counts once
    per path through it. This is the deployment's distribution of hops, against which
    training's uniform share over all M transitions is thin: on the built-in library 900 of
    3192 are ever used and 192 carry 80 % of the uses.
    """
    use = np.zeros(graph.num_transitions)
    for q in range(graph.num_skills):
        values = compute_values(graph, target_prefix(graph, q, fraction))
        for v in np.flatnonzero(graph.frame_skill != q):
            path = reconstruct_path(graph, values, int(v), max_segments)
            np.add.at(use, np.asarray(path.transitions, np.int64), 1.0)
    return use


class GraphSearchPlanner:
    """Global planner: argmin_v lambda_cost c(x, v) + V*(v), then NextHop pointer chasing."""

    name = "graph"

    def __init__(self, cfg: PlannerCfg = PlannerCfg()) -> None:
        self.cfg = cfg
        self._values: OrderedDict[tuple, tuple[SkillGraph, ValueTable]] = OrderedDict()

    def values(self, graph: SkillGraph, target: TargetSet) -> ValueTable:
        """Return (cached, LRU) V* / NextHop for a target set."""
        key = (graph.key or id(graph), target.key)
        hit = self._values.get(key)
        if hit is not None and hit[0] is graph:
            self._values.move_to_end(key)
            return hit[1]
        table = compute_values(graph, target)
        self._values[key] = (graph, table)
        while len(self._values) > self.cfg.value_cache_size:
            self._values.popitem(last=False)
        return table

    def plan(
        self, graph: SkillGraph, target: TargetSet, x: np.ndarray | None, candidates: Candidates
    ) -> Plan:
        """Pick the candidate with the lowest J and return its path to T."""
        table = self.values(graph, target)
        score = self.cfg.cost_weight * candidates.distance + table.v_star[candidates.nodes]
        entry = int(candidates.nodes[int(np.argmin(score))])
        return Plan(entry, reconstruct_path(graph, table, entry, self.cfg.max_segments))


def _hops_from(
    graph: SkillGraph, nodes: np.ndarray, lookahead: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return transitions leaving frames [v, v + lookahead] of each v's skill, for v in nodes.

    Returns (transition ids, cost from v = frames waited + hop cost, index of v in nodes).
    """
    nodes = np.asarray(nodes, np.int64)
    end = np.minimum(nodes + lookahead, graph.skill_offsets[graph.frame_skill[nodes] + 1] - 1)
    lo = np.searchsorted(graph.trans_src, nodes)
    hi = np.searchsorted(graph.trans_src, end, side="right")
    counts = np.maximum(hi - lo, 0)
    owner = np.repeat(np.arange(len(nodes)), counts)
    # Concatenated ranges [lo_i, hi_i) without a Python loop.
    t = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts - lo, counts)
    return t, (graph.trans_src[t] - nodes[owner]) + graph.trans_cost[t], owner


def _hop_path(graph: SkillGraph, entry: int, hops: list[int], cost: float) -> PlannedPath:
    """Lay out entry -> (run, hop)* -> T as segments."""
    segs, node = [], entry
    for t in hops:
        src, n = int(graph.trans_src[t]), int(graph.trans_num_buffers[t])
        segs.append(_segment(graph, node, src))
        if n:
            b = int(graph.trans_first_buffer[t])
            segs.append(_segment(graph, b, b + n - 1))
        node = int(graph.trans_dst[t])
    segs.append(_segment(graph, node, node))
    return PlannedPath(tuple(segs), tuple(int(t) for t in hops), float(cost), True)


class NearestNeighbourPlanner:
    """Local planner: nearest entry, then the cheapest one- or two-hop jump into T.

    Hops are searched among transitions leaving the next ``nn_lookahead`` frames of the
    entry's skill (and, for a second hop, of the first hop's landing skill); no global search.
    """

    name = "nn"

    def __init__(self, cfg: PlannerCfg = PlannerCfg()) -> None:
        self.cfg = cfg

    def plan(
        self, graph: SkillGraph, target: TargetSet, x: np.ndarray | None, candidates: Candidates
    ) -> Plan:
        """Return the nearest candidate and a short hop path from it toward T."""
        entry = int(candidates.nodes[int(np.argmin(candidates.distance))])
        if target.contains(entry):
            return Plan(entry, PlannedPath((_segment(graph, entry, entry),), (), 0.0, True))
        h = self.cfg.nn_lookahead
        t1, c1, _ = _hops_from(graph, np.array([entry]), h)
        into = target.contains(graph.trans_dst[t1])
        if np.any(into):
            i = int(np.argmin(np.where(into, c1, np.inf)))
            return Plan(entry, _hop_path(graph, entry, [int(t1[i])], c1[i]))
        # Two hops: from the landing frames of the cheapest first hops, one more hop into T.
        first = np.argsort(c1, kind="stable")[: self.cfg.nn_first_hops]
        t2, c2, owner = _hops_from(graph, graph.trans_dst[t1[first]], h)
        total = np.where(target.contains(graph.trans_dst[t2]), c1[first][owner] + c2, np.inf)
        if len(total) and np.isfinite(total.min()):
            j = int(np.argmin(total))
            hops = [int(t1[first[owner[j]]]), int(t2[j])]
            return Plan(entry, _hop_path(graph, entry, hops, float(total[j])))
        # No short hop into T: keep following the current skill (the scheduler replans).
        end = int(graph.skill_offsets[graph.frame_skill[entry] + 1]) - 1
        seg = _segment(graph, entry, end)
        return Plan(entry, PlannedPath((seg,), (), math.inf, False))


PLANNERS: dict[str, Callable[[PlannerCfg], Planner]] = {
    "graph": GraphSearchPlanner,
    "nn": NearestNeighbourPlanner,
}
"""Planner registry: name -> factory(PlannerCfg)."""


def make_planner(name: str, cfg: PlannerCfg = PlannerCfg()) -> Planner:
    """Return a planner by registry name ("graph" or "nn")."""
    try:
        return PLANNERS[name](cfg)
    except KeyError:
        raise KeyError(f"unknown planner '{name}' (have {sorted(PLANNERS)})") from None
