"""Skill-graph view: layout, colours, edge subsample, path and its scene nodes (layer: app).

The pure functions map a :class:`SkillGraph` to a 2D board in local coordinates (x = time
along the skill, z = skill row, y = 0): frame node ``(skill k, frame i)`` sits at
``x = i / max_len * width``, ``z = (K - 1 - k) * row_gap``; buffer node ``b_j`` of a transition
u -> v with N buffers sits at ``u + (v - u) * j / (N + 1)``. ``GraphView`` draws the board as
one point cloud (every node), one line-segment node (cross-skill transitions, a subsample
unless "all edges" is on) and two small nodes that move: the planned path and the current node.
Only what is drawn is subsampled; planning always runs on the full graph.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from switch_app.graph import SkillGraph

SKILL_COLOURS = np.array(
    [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ],
    np.uint8,
)
"""Skill row colours (tab10), cycled when there are more than ten skills."""
BUFFER_COLOUR = (205, 205, 205)
"""Colour of buffer nodes."""
PATH_COLOUR = (230, 20, 60)
"""Colour of the planned path and the current node."""


@dataclass(frozen=True)
class GraphViewCfg:
    """Board size and drawing limits."""

    width: float = 3.2
    """Board width, m: the longest skill spans it."""
    row_gap: float = 0.22
    """Vertical distance between skill rows, m."""
    max_edges: int = 1500
    """Cross-skill edges drawn while "all edges" is off (a fixed random subsample)."""
    max_path_points: int = 400
    """Points of the planned path polyline sent to the browser (evenly subsampled)."""
    point_size: float = 0.018
    """Node size, m."""
    seed: int = 0
    """Seed of the edge subsample."""


def node_layout(graph: SkillGraph, cfg: GraphViewCfg = GraphViewCfg()) -> np.ndarray:
    """Return (num_nodes, 3) float32 board positions of every node (frames, then buffers)."""
    k = graph.num_skills
    max_len = max(int(np.diff(graph.skill_offsets).max()) - 1, 1)
    frames = np.zeros((graph.num_frames, 3), np.float32)
    frames[:, 0] = graph.frame_index / max_len * cfg.width
    frames[:, 2] = (k - 1 - graph.frame_skill) * cfg.row_gap
    if graph.num_buffers == 0:
        return frames
    t = graph.buffer_transition
    u, v = frames[graph.trans_src[t]], frames[graph.trans_dst[t]]
    n = graph.trans_num_buffers[t].astype(np.float32)
    j = np.arange(graph.num_frames, graph.num_nodes) - graph.trans_first_buffer[t] + 1
    frac = (j / (n + 1.0)).astype(np.float32)[:, None]
    return np.concatenate([frames, u + (v - u) * frac]).astype(np.float32)


def node_colours(graph: SkillGraph) -> np.ndarray:
    """Return (num_nodes, 3) uint8 colours: frames by skill row, buffers grey."""
    frames = SKILL_COLOURS[graph.frame_skill % len(SKILL_COLOURS)]
    buffers = np.tile(np.array(BUFFER_COLOUR, np.uint8), (graph.num_buffers, 1))
    return np.concatenate([frames, buffers])


def edge_subsample(graph: SkillGraph, max_edges: int | None, seed: int = 0) -> np.ndarray:
    """Return sorted transition ids to draw: all of them, or a fixed random ``max_edges``."""
    m = graph.num_transitions
    if max_edges is None or m <= max_edges:
        return np.arange(m)
    return np.sort(np.random.default_rng(seed).choice(m, size=max_edges, replace=False))


def edge_segments(graph: SkillGraph, layout: np.ndarray, pick: np.ndarray) -> np.ndarray:
    """Return (len(pick), 2, 3) float32 segments u -> v of the picked transitions."""
    return np.stack([layout[graph.trans_src[pick]], layout[graph.trans_dst[pick]]], axis=1)


def edge_colours(graph: SkillGraph, pick: np.ndarray) -> np.ndarray:
    """Return (len(pick), 2, 3) uint8 colours: each end in its skill's colour, lightened."""
    ends = np.stack([graph.trans_src[pick], graph.trans_dst[pick]], axis=1)
    base = SKILL_COLOURS[graph.frame_skill[ends] % len(SKILL_COLOURS)].astype(np.float32)
    return (base + 0.45 * (255.0 - base)).astype(np.uint8)


def _segment_nodes(graph: SkillGraph, seg: object) -> np.ndarray:
    """Node ids of one path segment in any of the accepted forms (see ``path_nodes``)."""
    if hasattr(seg, "first_node"):
        first, last = int(seg.first_node), int(seg.last_node)  # type: ignore[attr-defined]
    elif isinstance(seg, dict) and "first_node" in seg:
        first, last = int(seg["first_node"]), int(seg["last_node"])
    else:
        skill, a, b = (seg["skill"], seg["first"], seg["last"]) if isinstance(seg, dict) else seg
        if isinstance(skill, str) and skill not in graph.skill_names:
            return np.zeros(0, np.int64)  # e.g. a "buffer" run without node ids: not drawn
        first, last = graph.frame_node(skill, int(a)), graph.frame_node(skill, int(b))
    first, last = max(first, 0), min(last, graph.num_nodes - 1)
    return np.arange(first, last + 1, dtype=np.int64)


def path_nodes(graph: SkillGraph, segments: Iterable[object] | None) -> np.ndarray:
    """Return the node ids (L,) int64 of a planned path.

    Each segment is a graph ``Segment`` (or a dict with ``first_node``/``last_node``), or a
    ``(skill, first_frame, last_frame)`` tuple/dict with a skill name or index.
    """
    parts = [_segment_nodes(graph, s) for s in (segments or ())]
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def path_polyline(layout: np.ndarray, nodes: np.ndarray, max_points: int) -> np.ndarray:
    """Return (P, 2, 3) float32 consecutive segments along the path (P + 1 <= max_points)."""
    if len(nodes) < 2:
        return np.zeros((0, 2, 3), np.float32)
    if len(nodes) > max_points:
        keep = np.unique(np.linspace(0, len(nodes) - 1, max_points).round().astype(np.int64))
        nodes = nodes[keep]
    pts = layout[nodes]
    return np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32)


def current_node(graph: SkillGraph, snap: dict) -> int | None:
    """Return the node the reference is on: the scheduler's node id, else (ref_skill, ref_frame)."""
    sched = snap.get("scheduler") or {}
    node = (sched.get("current") or {}).get("node", sched.get("node"))
    if isinstance(node, int | np.integer) and 0 <= node < graph.num_nodes:
        return int(node)
    try:
        return graph.frame_node(snap["ref_skill"], int(snap["ref_frame"]))
    except (KeyError, IndexError, TypeError):
        return None


def skill_label_positions(graph: SkillGraph, cfg: GraphViewCfg = GraphViewCfg()) -> np.ndarray:
    """Return (K, 3) label anchors left of each skill row."""
    k = graph.num_skills
    z = (k - 1 - np.arange(k)) * cfg.row_gap
    return np.stack([np.full(k, -0.08), np.zeros(k), z], axis=1).astype(np.float32)


class GraphView:
    """The skill graph as scene nodes under ``/graph``; ``update(snap)`` moves path and cursor."""

    def __init__(self, server, graph: SkillGraph, cfg: GraphViewCfg = GraphViewCfg(), **frame):
        self.server, self.graph, self.cfg = server, graph, cfg
        self.layout = node_layout(graph, cfg)
        self.root = server.scene.add_frame("/graph", show_axes=False, **frame)
        server.scene.add_point_cloud(
            "/graph/nodes",
            self.layout,
            node_colours(graph),
            point_size=cfg.point_size,
            point_shape="circle",
        )
        self.edges = None
        self.edges_drawn = self.show_all_edges(False)
        for name, pos in zip(graph.skill_names, skill_label_positions(graph, cfg), strict=True):
            server.scene.add_label(
                f"/graph/labels/{name}", name, position=tuple(pos), anchor="center-right"
            )
        self.path = None
        self.cursor = server.scene.add_icosphere(
            "/graph/current", radius=0.045, color=PATH_COLOUR, position=tuple(self.layout[0])
        )
        self._path_key: tuple | None = None

    def show_all_edges(self, show_all: bool) -> int:
        """Redraw the edge node with every transition or the subsample; return edges drawn."""
        pick = edge_subsample(self.graph, None if show_all else self.cfg.max_edges, self.cfg.seed)
        segs = edge_segments(self.graph, self.layout, pick)
        if len(segs) == 0:
            return 0
        self.edges = self.server.scene.add_line_segments(
            "/graph/edges", segs, edge_colours(self.graph, pick), thickness=0.003
        )
        self.edges_drawn = len(pick)
        return self.edges_drawn

    def update(self, snap: dict) -> None:
        """Move the current-node marker; redraw the path only when it changed."""
        node = current_node(self.graph, snap)
        if node is not None:
            self.cursor.position = tuple(self.layout[node])
        segments = scheduler_path(snap.get("scheduler") or {})
        key = _path_key(segments)
        if key == self._path_key:
            return
        self._path_key = key
        nodes = path_nodes(self.graph, segments)
        segs = path_polyline(self.layout, nodes, self.cfg.max_path_points)
        if self.path is not None:
            self.path.remove()
            self.path = None
        if len(segs):  # re-added: points and colours must keep one shape
            self.path = self.server.scene.add_line_segments(
                "/graph/path", segs, PATH_COLOUR, thickness=0.012
            )


def scheduler_path(sched: dict) -> Sequence[object]:
    """Return the planned path segments of a scheduler snapshot (empty when none)."""
    for key in ("path", "planned_path", "segments"):
        value = sched.get(key)
        if value:
            return value.get("segments", ()) if isinstance(value, dict) else value
    return ()


def _path_key(segments: Sequence[object]) -> tuple:
    """Return a hashable identity of a path (its segments' reprs) to skip redundant redraws."""
    return tuple(repr(s) for s in segments)
