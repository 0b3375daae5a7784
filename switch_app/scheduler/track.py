"""Track: a planned graph path laid out as per-step, world-aligned targets (layer: scheduler).

A track is what the scheduler replays: for each policy step the target frame (a buffer step
targets its first non-buffer successor), kappa, the graph node and the planar transform
(yaw, xy) of its segment, mapping library coordinates to the world. Segment 0 is placed by
the caller (on the robot's measured root, or kept from the previous track); every later
segment is ``planar_align``-ed onto the previous one's last frame, so the reference root is
continuous across hops. Optional leading *entry buffers* (graph node -1) hold the entry frame
with kappa counting down when the robot is attached at distance c > 0, using the graph's own
buffer rule on c, as in training (paper Sec. III-B).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from switch_app.graph.planners import Plan, Segment, TargetSet
from switch_app.graph.skill_graph import SkillGraph
from switch_app.reference.frame import FrameTable, yaw_of
from switch_app.reference.players import planar_align

Transform = tuple[float, np.ndarray]
"""Planar transform (yaw rad, xy (2,) m): p_w = R_z(yaw) p_lib + xy."""

IDENTITY: Transform = (0.0, np.zeros(2))


def compose(a: Transform, b: Transform) -> Transform:
    """Return a o b (apply b first, then a)."""
    c, s = np.cos(a[0]), np.sin(a[0])
    bx, by = b[1]
    return a[0] + b[0], a[1] + np.array([c * bx - s * by, s * bx + c * by])


def align_to_pose(table: FrameTable, frame: int, xy: np.ndarray, yaw: float) -> Transform:
    """Return the transform putting ``frame``'s root at world xy (2,) with heading ``yaw``."""
    rot = float(yaw - yaw_of(table.root_quat_w[frame].astype(np.float64)))
    c, s = np.cos(rot), np.sin(rot)
    p = table.root_pos_w[frame, :2].astype(np.float64)
    rotated = np.array([c * p[0] - s * p[1], s * p[0] + c * p[1]])
    return rot, np.asarray(xy, np.float64)[:2] - rotated


@dataclass(frozen=True, eq=False)
class Track:
    """An installed reference of L steps over S planar segments."""

    frame: np.ndarray
    """(L,) int64 global frame id of each step's target."""
    kappa: np.ndarray
    """(L,) int64 steps left in the buffer chain (0 outside buffers)."""
    node: np.ndarray
    """(L,) int64 graph node of each step (-1 on entry buffers)."""
    seg: np.ndarray
    """(L,) int64 transform index of each step."""
    allowance: np.ndarray
    """(L,) float64 d added to A and B at each step (buffer gaps, decaying after)."""
    yaw: np.ndarray
    """(S,) rad."""
    xy: np.ndarray
    """(S, 2) m."""
    target: TargetSet
    """The target set the path was planned to."""
    reach: int
    """First step whose node is in ``target``; -1 when the path does not reach it."""
    end: str
    """What happens at the last step: ``loop`` / ``replan`` (plan again) or ``hold``."""
    plan: Plan
    """The planner's answer the track was built from."""
    entry_distance: float = 0.0
    """c(x, entry): distance from the robot state to the entry frame (d units)."""
    entry_buffers: int = 0
    """Leading entry-buffer steps."""

    @property
    def length(self) -> int:
        """Number of steps L."""
        return len(self.frame)

    def transform(self, i: int) -> Transform:
        """Return the planar transform of step i."""
        s = int(self.seg[i])
        return float(self.yaw[s]), self.xy[s]


def _segment_steps(graph: SkillGraph, seg: Segment) -> tuple[np.ndarray, np.ndarray, float]:
    """Return (nodes (n,), target frames (n,), hop distance d for buffer chains else 0)."""
    nodes = np.arange(seg.first_node, seg.last_node + 1, dtype=np.int64)
    if seg.kind == "skill":
        return nodes, nodes, 0.0
    t = int(graph.buffer_transition[seg.first_node - graph.num_frames])
    return nodes, graph.reference_frame(nodes), float(graph.trans_distance[t])


def _extended(graph: SkillGraph, plan: Plan, extend: bool) -> list[Segment]:
    """Return the plan's segments; the last one runs to its skill's end when ``extend``.

    A path cut inside a buffer chain gets the chain's target frame as a last segment.
    """
    segs = list(plan.path.segments)
    last = segs[-1]
    if last.kind == "buffer":
        v = int(graph.reference_frame(np.array([last.last_node]))[0])
        segs.append(Segment("skill", v, v))
    elif extend:
        end = int(graph.skill_offsets[graph.frame_skill[last.first_node] + 1]) - 1
        segs[-1] = Segment("skill", last.first_node, end)
    return segs


def _allowance(chains: list[tuple[int, int, float]], length: int, settle: int) -> np.ndarray:
    """Per-step allowance: d on each chain [a, b), then decaying linearly over ``settle``."""
    out = np.zeros(length)
    for a, b, d in chains:
        out[a:b] = np.maximum(out[a:b], d)
        tail = np.arange(b, min(b + settle, length))
        out[tail] = np.maximum(out[tail], d * (1.0 - (tail - b + 1) / (settle + 1)))
    return out


@dataclass
class _Layout:
    """Per-segment step arrays and transforms collected by :func:`build_track`."""

    node: list[np.ndarray]
    frame: list[np.ndarray]
    kappa: list[np.ndarray]
    seg: list[np.ndarray]
    chains: list[tuple[int, int, float]]
    yaw: list[float]
    xy: list[np.ndarray]

    def add(self, node, frame, kappa, transform: Transform | None) -> int:
        """Append a run of steps (a new segment when ``transform`` is given); return its start."""
        if transform is not None:
            self.yaw.append(float(transform[0]))
            self.xy.append(np.asarray(transform[1], np.float64))
        first = sum(len(n) for n in self.node)
        self.node.append(node)
        self.frame.append(frame)
        self.kappa.append(kappa)
        self.seg.append(np.full(len(node), len(self.yaw) - 1, np.int64))
        return first


def _lay_out(graph, table, segs, entry_frame, entry_buffers, entry_distance, start) -> _Layout:
    """Lay out entry buffers then each segment, aligning every segment onto the previous one."""
    n0 = int(entry_buffers)
    out = _Layout([], [], [], [], [], [], [])
    out.add(
        np.full(n0, -1, np.int64),
        np.full(n0, entry_frame, np.int64),
        np.arange(n0, 0, -1, dtype=np.int64),
        start,
    )
    if n0:
        out.chains.append((0, n0, float(entry_distance)))
    prev = entry_frame
    for i, s in enumerate(segs):
        nd, fr, d = _segment_steps(graph, s)
        # Segment 0 continues the entry buffers; later ones start where the previous ended.
        t = (
            None
            if i == 0
            else compose((out.yaw[-1], out.xy[-1]), planar_align(table, prev, int(fr[0])))
        )
        first = out.add(nd, fr, graph.kappa(nd).astype(np.int64), t)
        if s.kind == "buffer":
            out.chains.append((first, first + len(nd), d))
        prev = int(fr[-1])
    return out


def build_track(
    graph: SkillGraph,
    table: FrameTable,
    plan: Plan,
    target: TargetSet,
    start: Transform,
    entry_distance: float = 0.0,
    entry_buffers: int = 0,
    end: str = "replan",
    settle_steps: int = 25,
    reach: int | None = None,
) -> Track:
    """Lay a plan out step by step, extended along the target skill when it reaches T.

    Args:
        graph: the graph the plan was made on.
        table: frame table of the same library (for root poses).
        plan: the planner's entry and path.
        target: the target set the path was planned to.
        start: transform of the first segment (and of the entry buffers).
        entry_distance: c(x, entry), the gap the entry buffers bridge (d units).
        entry_buffers: leading steps holding the entry frame with kappa n..1.
        end: ``loop`` / ``hold`` when the path reaches T (it then runs to the skill's end),
            otherwise forced to ``replan``.
        settle_steps: steps over which a buffer gap's allowance decays to 0.
        reach: override of the first step counted as "in T" (a start inside the skill).

    """
    segs = _extended(graph, plan, plan.path.reached)
    entry_frame = int(graph.reference_frame(np.array([plan.entry]))[0])
    lay = _lay_out(graph, table, segs, entry_frame, entry_buffers, entry_distance, start)
    node = np.concatenate(lay.node)
    hit = np.flatnonzero((node >= 0) & target.contains(node))
    if reach is None:
        reach = int(hit[0]) if len(hit) and plan.path.reached else -1
    return Track(
        frame=np.concatenate(lay.frame),
        kappa=np.concatenate(lay.kappa),
        node=node,
        seg=np.concatenate(lay.seg),
        allowance=_allowance(lay.chains, len(node), settle_steps),
        yaw=np.array(lay.yaw, np.float64),
        xy=np.array(lay.xy, np.float64),
        target=target,
        reach=reach,
        end=end if plan.path.reached else "replan",
        plan=plan,
        entry_distance=float(entry_distance),
        entry_buffers=int(entry_buffers),
    )


def describe_track(graph: SkillGraph, track: Track) -> dict:
    """Return plain data for UI/logs: skill segments, hops (distance, buffers), cost, entry."""
    names, fi = graph.skill_names, graph.frame_index
    segments = []
    for s in _extended(graph, track.plan, track.plan.path.reached):
        if s.kind == "skill":
            k = names[graph.frame_skill[s.first_node]]
            segments.append((k, int(fi[s.first_node]), int(fi[s.last_node])))
    hops = []
    for t in track.plan.path.transitions:
        u, v = int(graph.trans_src[t]), int(graph.trans_dst[t])
        hops.append(
            {
                "from": (names[graph.frame_skill[u]], int(fi[u])),
                "to": (names[graph.frame_skill[v]], int(fi[v])),
                "distance": float(graph.trans_distance[t]),
                "buffers": int(graph.trans_num_buffers[t]),
                "height_gap": float(graph.trans_height_gap[t]),
                "vz_gap": float(graph.trans_vz_gap[t]),
            }
        )
    e = int(graph.reference_frame(np.array([track.plan.entry]))[0])
    return {
        "entry": {
            "skill": names[graph.frame_skill[e]],
            "frame": int(fi[e]),
            "distance": track.entry_distance,
            "buffers": track.entry_buffers,
        },
        "segments": segments,
        "transitions": hops,
        "cost": float(track.plan.path.cost),
        "reached": bool(track.plan.path.reached),
        "truncated": bool(track.plan.path.truncated),
        "target": track.target.key,
        "reach_steps": int(track.reach),
        "steps": track.length,
        "end": track.end,
    }
