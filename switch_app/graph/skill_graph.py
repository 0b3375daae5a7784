"""SkillGraph: frames, cross-skill transitions and buffer nodes as flat numpy arrays (layer: graph).

Node ids: the F reference frames come first, skills concatenated in library order (node id =
flat frame index), then the buffer nodes, grouped per transition in transition order with ids
increasing along each chain. A *transition* is one cross-skill connection u -> v (frames of
different skills) with distance d and N >= 0 buffer nodes; it becomes the N + 1 edges
u -> b_1 -> ... -> b_N -> v. Consecutive frames of a skill are joined by one edge each.

The stored data (what the cache holds) are the skills, the frame features and the transition
table; edges, buffer tables and the sparse cost matrices are derived lazily.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from switch_app.graph.config import HOLD_COST, GraphCfg, parse_frame_range
from switch_app.graph.costs import hop_cost, hop_edge_costs, num_buffer_nodes

EDGE_CONSECUTIVE = 0
"""Edge kind: frame t -> t + 1 of one skill."""
EDGE_HOP = 1
"""Edge kind: the first edge of a cross-skill transition (to a buffer or straight to v)."""
EDGE_BUFFER = 2
"""Edge kind: an edge leaving a buffer node."""


@dataclass(frozen=True, eq=False)
class SkillGraph:
    """A directed skill graph over a motion library (arrays, no per-node Python objects)."""

    skill_names: tuple[str, ...]
    """K skill names in library order."""
    skill_offsets: np.ndarray
    """(K + 1,) int64: skill k owns frame nodes [skill_offsets[k], skill_offsets[k + 1])."""
    features: np.ndarray
    """(F, D) float32 local matching features of every frame (see features.py)."""
    trans_src: np.ndarray
    """(M,) int64 source frame node of each transition, sorted by (src, dst)."""
    trans_dst: np.ndarray
    """(M,) int64 destination frame node (another skill)."""
    trans_distance: np.ndarray
    """(M,) float64 state distance d (training weight)."""
    trans_num_buffers: np.ndarray
    """(M,) int32 buffer nodes N on the transition."""
    trans_height_gap: np.ndarray
    """(M,) float64 root (pelvis) height difference |z_u - z_v| of the transition, m
    (deployment cost only)."""
    trans_vz_gap: np.ndarray
    """(M,) float64 root vertical-velocity difference |vz_u - vz_v| of the transition, m/s
    (deployment cost only)."""
    cfg: GraphCfg
    """Configuration the graph was built with (costs derive from it)."""
    key: str = ""
    """Cache key (library content + cfg hash); empty for hand-built graphs."""
    library_name: str = ""
    """Name of the motion library the graph was built from."""

    def __post_init__(self) -> None:
        f, m = self.num_frames, len(self.trans_src)
        if self.skill_offsets[0] != 0 or np.any(np.diff(self.skill_offsets) < 1):
            raise ValueError("skill_offsets must start at 0 and grow by >= 1 frame per skill")
        if len(self.skill_offsets) != len(self.skill_names) + 1 or len(self.features) != f:
            raise ValueError("skill_offsets / features do not match the skills")
        for a in (
            self.trans_dst,
            self.trans_distance,
            self.trans_num_buffers,
            self.trans_height_gap,
            self.trans_vz_gap,
        ):
            if len(a) != m:
                raise ValueError("transition arrays differ in length")
        if m and (self.trans_src.min() < 0 or max(self.trans_src.max(), self.trans_dst.max()) >= f):
            raise ValueError("transition endpoints must be frame nodes")
        if m and np.any(self.frame_skill[self.trans_src] == self.frame_skill[self.trans_dst]):
            raise ValueError("transitions must join different skills")
        for spec in self.cfg.hold:
            name = parse_frame_range(spec, "graph.hold")[0]
            if name not in self.skill_names:
                raise ValueError(
                    f"graph.hold: {spec!r} names skill '{name}', which library "
                    f"'{self.library_name}' does not have (skills: {', '.join(self.skill_names)})"
                )

    # ---- sizes -----------------------------------------------------------------------------
    @property
    def num_skills(self) -> int:
        """Number of skills K."""
        return len(self.skill_names)

    @property
    def num_frames(self) -> int:
        """Number of reference-frame nodes F."""
        return int(self.skill_offsets[-1])

    @property
    def num_transitions(self) -> int:
        """Number of cross-skill transitions M."""
        return len(self.trans_src)

    @property
    def num_buffers(self) -> int:
        """Number of buffer nodes."""
        return int(self.trans_num_buffers.sum())

    @property
    def num_nodes(self) -> int:
        """Frames plus buffer nodes."""
        return self.num_frames + self.num_buffers

    # ---- frame tables ----------------------------------------------------------------------
    @functools.cached_property
    def frame_skill(self) -> np.ndarray:
        """(F,) int32 skill index of each frame node."""
        return np.repeat(np.arange(self.num_skills, dtype=np.int32), np.diff(self.skill_offsets))

    @functools.cached_property
    def frame_index(self) -> np.ndarray:
        """(F,) int32 frame index of each frame node within its skill."""
        return (np.arange(self.num_frames) - self.skill_offsets[self.frame_skill]).astype(np.int32)

    def skill_index(self, name: str) -> int:
        """Return the index of a skill by name."""
        try:
            return self.skill_names.index(name)
        except ValueError:
            raise KeyError(f"graph has no skill '{name}' (has {self.skill_names})") from None

    def skill_length(self, skill: int) -> int:
        """Return the number of frames of skill ``skill``."""
        return int(self.skill_offsets[skill + 1] - self.skill_offsets[skill])

    def frame_node(self, skill: int | str, frame: int) -> int:
        """Return the node id of frame ``frame`` of a skill (index or name)."""
        k = self.skill_index(skill) if isinstance(skill, str) else skill
        if not 0 <= frame < self.skill_length(k):
            raise IndexError(f"skill '{self.skill_names[k]}' has {self.skill_length(k)} frames")
        return int(self.skill_offsets[k] + frame)

    # ---- buffer tables ---------------------------------------------------------------------
    @functools.cached_property
    def trans_first_buffer(self) -> np.ndarray:
        """(M,) int64 node id of each transition's first buffer node (-1 when N = 0)."""
        start = self.num_frames + np.concatenate([[0], np.cumsum(self.trans_num_buffers)[:-1]])
        return np.where(self.trans_num_buffers > 0, start, -1).astype(np.int64)

    @functools.cached_property
    def buffer_transition(self) -> np.ndarray:
        """(NB,) int64 transition that owns each buffer node."""
        return np.repeat(np.arange(self.num_transitions), self.trans_num_buffers)

    @functools.cached_property
    def buffer_target(self) -> np.ndarray:
        """(NB,) int64 frame node that is each buffer's first non-buffer successor (its v)."""
        return self.trans_dst[self.buffer_transition]

    @functools.cached_property
    def buffer_kappa(self) -> np.ndarray:
        """(NB,) int32 steps left to the end of the buffer segment: N for b_1 ... 1 for b_N."""
        first = self.trans_first_buffer[self.buffer_transition]
        n = self.trans_num_buffers[self.buffer_transition]
        return (n - (np.arange(self.num_frames, self.num_nodes) - first)).astype(np.int32)

    def reference_frame(self, nodes: np.ndarray) -> np.ndarray:
        """Return the frame node whose state is the reward target of each node (..., int64)."""
        nodes = np.asarray(nodes, np.int64)
        buf = np.clip(nodes - self.num_frames, 0, max(self.num_buffers - 1, 0))
        if self.num_buffers == 0:
            return nodes.copy()
        return np.where(nodes < self.num_frames, nodes, self.buffer_target[buf])

    def kappa(self, nodes: np.ndarray) -> np.ndarray:
        """Return kappa per node: 0 on frames, steps to the end of the buffer segment on buffers."""
        nodes = np.asarray(nodes, np.int64)
        if self.num_buffers == 0:
            return np.zeros(nodes.shape, np.int32)
        buf = np.clip(nodes - self.num_frames, 0, self.num_buffers - 1)
        return np.where(nodes < self.num_frames, 0, self.buffer_kappa[buf]).astype(np.int32)

    # ---- edges and costs -------------------------------------------------------------------
    @functools.cached_property
    def trans_cost(self) -> np.ndarray:
        """(M,) float64 deployment cost of each whole hop (d + lambda_sw, + N if counted)."""
        cost = hop_cost(self.trans_distance, self.trans_num_buffers, self.cfg, self.root_gap)
        return cost + self.trans_hold_cost

    @functools.cached_property
    def trans_hold_cost(self) -> np.ndarray:
        """(M,) float64: ``HOLD_COST`` for hops out of a ``cfg.hold`` range, else 0."""
        held = np.zeros(len(self.trans_src), bool)
        skill, frame = self.frame_skill[self.trans_src], self.frame_index[self.trans_src]
        for spec in self.cfg.hold:
            name, lo, hi = parse_frame_range(spec, "graph.hold")
            held |= (skill == self.skill_index(name)) & (frame >= lo) & (frame <= hi)
        return np.where(held, HOLD_COST, 0.0)

    @property
    def root_gap(self) -> tuple[np.ndarray, np.ndarray]:
        """(trans_height_gap, trans_vz_gap): what the deployment cost reads of the root."""
        return self.trans_height_gap, self.trans_vz_gap

    @functools.cached_property
    def edges(self) -> dict[str, np.ndarray]:
        """Edge table (E,): ``src``, ``dst``, ``kind``, ``transition``, ``cost``, ``weight``."""
        return _edge_table(self)

    @functools.cached_property
    def run_break(self) -> np.ndarray:
        """(N_nodes,) bool: the node's +1 successor is not its in-segment successor.

        True on the last frame of each skill and on the last buffer of each chain; used to
        compress paths into segments of consecutive node ids.
        """
        out = np.zeros(self.num_nodes, bool)
        out[self.skill_offsets[1:] - 1] = True
        has = self.trans_num_buffers > 0
        out[self.trans_first_buffer[has] + self.trans_num_buffers[has] - 1] = True
        return out

    @functools.cached_property
    def cost_matrix(self) -> sp.csr_array:
        """(N_nodes, N_nodes) CSR deployment costs, row = source node."""
        e = self.edges
        n = self.num_nodes
        return sp.csr_array((e["cost"], (e["src"], e["dst"])), shape=(n, n))

    @functools.cached_property
    def reverse_cost_matrix(self) -> sp.csr_array:
        """The transposed cost matrix in CSR (row = destination), for reverse Dijkstra."""
        return self.cost_matrix.T.tocsr()

    def nbytes(self) -> int:
        """Return the bytes held by the stored arrays (features + transitions)."""
        arrays = (
            self.skill_offsets,
            self.features,
            self.trans_src,
            self.trans_dst,
            self.trans_distance,
            self.trans_num_buffers,
            self.trans_height_gap,
            self.trans_vz_gap,
        )
        return int(sum(a.nbytes for a in arrays))

    def summary(self) -> dict[str, int]:
        """Return node and edge counts for reports and the CLI."""
        return {
            "skills": self.num_skills,
            "frames": self.num_frames,
            "buffer_nodes": self.num_buffers,
            "nodes": self.num_nodes,
            "edges": int(len(self.edges["src"])),
            "consecutive_edges": int(self.num_frames - self.num_skills),
            "cross_skill_edges": self.num_transitions,
            "cross_skill_edges_with_buffers": int(np.count_nonzero(self.trans_num_buffers)),
        }


def _edge_table(g: SkillGraph) -> dict[str, np.ndarray]:
    """Assemble all edges: consecutive, then one hop edge + N buffer edges per transition."""
    f = g.num_frames
    frames = np.arange(f, dtype=np.int64)
    consec = frames[~np.isin(frames, g.skill_offsets[1:] - 1)]
    n = g.trans_num_buffers.astype(np.int64)
    first_cost, buffer_cost = hop_edge_costs(g.trans_distance, n, g.cfg, g.root_gap)
    first_cost = first_cost + g.trans_hold_cost
    # Hop edge: u -> b_1 (or straight to v when N = 0).
    hop_dst = np.where(n > 0, g.trans_first_buffer, g.trans_dst)
    # Buffer edges: b_k -> b_{k+1}, and b_N -> v.
    b = np.arange(f, g.num_nodes, dtype=np.int64)
    last = g.kappa(b) == 1
    buf_dst = np.where(last, g.buffer_target, b + 1)
    t = g.buffer_transition
    m = g.num_transitions
    return {
        "src": np.concatenate([consec, g.trans_src, b]),
        "dst": np.concatenate([consec + 1, hop_dst, buf_dst]),
        "kind": np.concatenate(
            [
                np.full(len(consec), EDGE_CONSECUTIVE, np.uint8),
                np.full(m, EDGE_HOP, np.uint8),
                np.full(len(b), EDGE_BUFFER, np.uint8),
            ]
        ),
        "transition": np.concatenate([np.full(len(consec), -1), np.arange(m), t]),
        "cost": np.concatenate([np.ones(len(consec)), first_cost, buffer_cost[t]]),
        "weight": np.concatenate([np.ones(len(consec)), g.trans_distance, np.zeros(len(b))]),
    }


def make_graph(
    skill_names: tuple[str, ...] | list[str],
    skill_lengths: list[int] | np.ndarray,
    features: np.ndarray | None,
    src: np.ndarray,
    dst: np.ndarray,
    distance: np.ndarray,
    cfg: GraphCfg,
    key: str = "",
    library_name: str = "",
    num_buffers: np.ndarray | None = None,
    height_gap: np.ndarray | None = None,
    vz_gap: np.ndarray | None = None,
) -> SkillGraph:
    """Assemble a SkillGraph from transitions (flat frame ids), sorting them by (src, dst).

    Buffer counts follow ``cfg``'s rule unless ``num_buffers`` is given (hand-built graphs);
    ``features`` may be None for graphs used only for planning (zeros of width 1);
    ``height_gap`` / ``vz_gap`` (M,) are each transition's root height / vertical-velocity
    differences, m and m/s (None: zeros).
    """
    offsets = np.concatenate([[0], np.cumsum(np.asarray(skill_lengths, np.int64))])
    if features is None:
        features = np.zeros((int(offsets[-1]), 1), np.float32)
    src, dst = np.asarray(src, np.int64).ravel(), np.asarray(dst, np.int64).ravel()
    distance = np.asarray(distance, np.float64).ravel()
    nb = num_buffer_nodes(distance, cfg) if num_buffers is None else np.asarray(num_buffers)

    def per_hop(a):
        return np.zeros(len(src)) if a is None else np.asarray(a, np.float64).ravel()

    gap, vgap = per_hop(height_gap), per_hop(vz_gap)
    order = np.lexsort((dst, src))
    pairs = np.stack([src[order], dst[order]], axis=1)
    if len(pairs) > 1 and np.any(np.all(pairs[1:] == pairs[:-1], axis=1)):
        raise ValueError("duplicate transition (same src and dst)")
    return SkillGraph(
        skill_names=tuple(skill_names),
        skill_offsets=offsets,
        features=np.ascontiguousarray(features, np.float32),
        trans_src=src[order],
        trans_dst=dst[order],
        trans_distance=distance[order],
        trans_num_buffers=nb.astype(np.int32)[order],
        trans_height_gap=gap[order],
        trans_vz_gap=vgap[order],
        cfg=cfg,
        key=key,
        library_name=library_name,
    )
