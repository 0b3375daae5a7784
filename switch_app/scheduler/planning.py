"""One scheduler planning step: entry check, planner call, NN two-stage, track (layer: scheduler).

:class:`EntryPlanner` holds what planning needs that does not change online (entry index,
both planners with their V* caches, loop skills, T_rec) and turns a :class:`PlanRequest`
into a :class:`PlanResult`; the scheduler keeps all the mutable state.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import minimum_filter1d

from switch_app.graph.costs import num_buffer_nodes
from switch_app.graph.planners import (
    PLANNERS,
    Plan,
    PlannedPath,
    Segment,
    TargetSet,
    make_entry_index,
    make_planner,
    target_prefix,
)
from switch_app.graph.skill_graph import SkillGraph
from switch_app.reference.frame import FrameTable
from switch_app.scheduler.config import SchedulerCfg, make_planner_cfg
from switch_app.scheduler.entry import EntryDecision, gather_candidates, select_entry
from switch_app.scheduler.track import Track, Transform, align_to_pose, build_track
from switch_app.sim.state import gravity_b, tilt_gap


@dataclass(frozen=True)
class PlanRequest:
    """What one trigger asks the planner."""

    trigger: str
    """``init``, ``command``, ``approaching_end``, ``drift``, ``recovery``, ``recovery_stage2``."""
    x: np.ndarray
    """(D,) features of the measured robot state."""
    robot_xy: np.ndarray
    """(2,) measured root position, m (world)."""
    robot_yaw: float
    """Measured root heading, rad (world)."""
    robot_height: float
    """Measured root height above the floor, m."""
    target: TargetSet
    """T to plan to: T_cmd, or T_rec during an NN two-stage recovery."""
    cmd_target: TargetSet
    """T_cmd (the two-stage plan is considered only when ``target`` is T_cmd)."""
    current: int
    """Frame node being tracked (-1: none, e.g. after an e-stop)."""
    current_transform: Transform
    """World placement of the tracked frame's segment."""
    planner: str
    """``graph`` or ``nn``."""
    limit: float
    """Entry distance at or above which there is no safe entry (B, or the recovery limit)."""
    robot_gravity: np.ndarray | None = None
    """(3,) unit gravity direction in the measured root frame (None: no tilt gate)."""


@dataclass(frozen=True)
class PlanResult:
    """The outcome of a planning step."""

    decision: EntryDecision
    """The entry check (``estop`` means no track)."""
    track: Track | None
    """The track to install (None when the entry check deferred)."""
    two_stage: bool
    """Whether the track goes to T_rec first (NN recovery)."""
    latency_ms: float
    """Wall time of the step, ms."""


def loop_skills(table: FrameTable, cfg: SchedulerCfg) -> frozenset[int]:
    """Return the indices of skills that loop at their end (by tag or name)."""
    tags = set(cfg.loop_tags)
    return frozenset(
        k
        for k, c in enumerate(table.library.clips)
        if c.name in cfg.loop_skills or tags & set(c.tags)
    )


def recovery_target(graph: SkillGraph, table: FrameTable, cfg: SchedulerCfg) -> TargetSet | None:
    """Return T_rec (the recovery skill's prefix), or None when the library has none."""
    names = [cfg.recovery_skill] if cfg.recovery_skill in graph.skill_names else []
    names += [c.name for c in table.library.clips if "recovery" in c.tags]
    return target_prefix(graph, names[0], cfg.tau) if names else None


class EntryPlanner:
    """Entry check + planner + track layout for the online scheduler."""

    def __init__(
        self,
        graph: SkillGraph,
        table: FrameTable,
        cfg: SchedulerCfg,
        weights: np.ndarray | None = None,
    ) -> None:
        """``weights`` (D,): feature weights of the entry distance (None: the paper's d)."""
        self.graph, self.table, self.cfg, self.weights = graph, table, cfg, weights
        pcfg = make_planner_cfg(cfg)
        self.index = make_entry_index(graph, pcfg)
        self.planners = {name: make_planner(name, pcfg) for name in PLANNERS}
        self.loop = loop_skills(table, cfg)
        self.recovery_target = recovery_target(graph, table, cfg)
        self.root_height = table.root_pos_w[:, 2].astype(np.float64)  # (F,) m
        self.max_height_gap = graph.cfg.max_root_height_gap
        """Entries whose root height differs more from the robot's are not eligible (m)."""
        self.root_gravity = gravity_b(table.root_quat_w.astype(np.float64))  # (F, 3)
        v = cfg.recovery_still_joint_vel
        self.still = None
        """(F,) frames at rest for 0.5 s around them, the only recovery entries while one is
        in reach (None: no gate); a key's end, where the motion only turns, is not one. Each
        clip is filtered on its own, so a clip's last frames are not judged by the next
        clip's first (``mode='nearest'`` at the clip's ends)."""
        if v is not None:
            slow = (np.abs(table.joint_vel).max(axis=1) < v).astype(np.uint8)
            self.still = np.zeros(table.num_frames, dtype=bool)
            for a, n in zip(table.skill_start, table.skill_len, strict=True):
                self.still[a : a + n] = minimum_filter1d(slow[a : a + n], size=25, mode="nearest")

    def plan(self, req: PlanRequest) -> PlanResult:
        """Run the entry check and, unless it defers, the planner; lay out the track."""
        t0, cfg = time.perf_counter(), self.cfg
        eligible = np.abs(self.root_height - req.robot_height) <= self.max_height_gap
        gates = [eligible]
        if cfg.max_entry_tilt_gap is not None and req.robot_gravity is not None:
            gap = tilt_gap(self.root_gravity, req.robot_gravity)
            gates.insert(0, eligible & (gap <= cfg.max_entry_tilt_gap))
        if req.trigger in cfg.drift_window_triggers and cfg.drift_window_s is not None:
            near = self._near_tracked(req.current, cfg.drift_window_s)
            if near is not None:  # stay near the tracked frame if any such frame is in reach
                gates = [g & near for g in gates] + gates
        if req.trigger == "recovery" and self.still is not None:
            gates = [g & self.still for g in gates] + gates  # at rest like the robot, if any
        for mask in gates:  # tilted like the robot if any such frame is below the limit
            cands = gather_candidates(
                self.index, req.x, cfg.k, req.current, req.target, mask, self.weights
            )
            if len(cands.nodes) and cands.distance[0] < req.limit:
                break
        dec = select_entry(cands, cfg.A, req.limit, req.planner, req.current, req.target)
        if dec.kind == "estop":
            return PlanResult(dec, None, False, 1e3 * (time.perf_counter() - t0))
        plan = self.planners[req.planner].plan(self.graph, req.target, req.x, dec.candidates)
        target, two_stage = req.target, False
        first = self._first_stage(plan, req, dec)
        if first is not None:
            plan, target, two_stage = first, self.recovery_target, True
        c = float(dec.candidates.distance[dec.candidates.nodes == plan.entry][0])
        if req.trigger == "recovery" and cfg.recovery_rewind_still > 0:
            plan = self._rewind_still(plan)
        if plan.entry == req.current:  # keep following: same frame, same world placement
            start, c = req.current_transform, 0.0
        else:  # a new entry is placed on the robot's measured root
            start = align_to_pose(self.table, plan.entry, req.robot_xy, req.robot_yaw)
        settle = cfg.recovery_settle_steps if req.trigger == "recovery" else cfg.settle_steps
        track = self._layout(plan, target, start, c, settle=settle)
        return PlanResult(dec, track, two_stage, 1e3 * (time.perf_counter() - t0))

    def _near_tracked(self, node: int, window_s: float) -> np.ndarray | None:
        """(F,) bool: frames of ``node``'s skill within ``window_s`` of it (None: no frame)."""
        t = self.table
        if not 0 <= node < t.num_frames:  # nothing tracked, or on a buffer
            return None
        k = int(t.skill_of[node])
        lo, hi = int(t.skill_start[k]), int(t.skill_start[k] + t.skill_len[k])
        w = int(round(window_s * t.library.fps))
        near = np.zeros(t.num_frames, dtype=bool)
        near[max(lo, node - w) : min(hi, node + w + 1)] = True
        return near

    def _rewind_still(self, plan: Plan) -> Plan:
        """Move an entry back to the first frame of the still stretch it lies in (if any).

        The entry distance ``c`` of the chosen frame is kept: the frames it moves over are
        within ``recovery_rewind_still`` rad and 2 cm of it.
        """
        first = plan.path.segments[0]
        if first.kind != "skill" or first.first_node != plan.entry:
            return plan
        t, e = self.table, int(plan.entry)
        lo = int(t.skill_start[t.skill_of[e]])
        joints, root = t.joint_pos, t.root_pos_w
        start = e
        while start > lo and (
            np.abs(joints[start - 1] - joints[e]).max() <= self.cfg.recovery_rewind_still
            and np.linalg.norm(root[start - 1] - root[e]) <= 0.02
        ):
            start -= 1
        if start == e:
            return plan
        segments = (Segment("skill", start, first.last_node), *plan.path.segments[1:])
        return Plan(start, dataclasses.replace(plan.path, segments=segments))

    def _first_stage(self, plan: Plan, req: PlanRequest, dec: EntryDecision) -> Plan | None:
        """NN only: when T_cmd is out of reach but T_rec is not, return the plan to T_rec.

        Not when the entry already lies in the recovery skill: following it on (NN's fallback)
        is stage one, and a plan back to its prefix would send a half-risen robot down again.
        """
        rec = self.recovery_target
        if req.planner != "nn" or plan.path.reached or rec is None:
            return None
        if req.trigger == "recovery_stage2" or req.target.key != req.cmd_target.key:
            return None
        g = self.graph
        if rec.key == req.target.key or g.frame_skill[plan.entry] == g.frame_skill[rec.nodes[0]]:
            return None
        first = self.planners["nn"].plan(self.graph, rec, req.x, dec.candidates)
        return first if first.path.reached else None

    def _layout(
        self,
        plan: Plan,
        target: TargetSet,
        start: Transform,
        c: float,
        reach: int | None = None,
        settle: int | None = None,
    ) -> Track:
        g = self.graph
        end = "loop" if int(g.frame_skill[target.nodes[0]]) in self.loop else "hold"
        nb = int(num_buffer_nodes(np.array([c]), g.cfg)[0])
        return build_track(
            g, self.table, plan, target, start, c, nb, end,
            self.cfg.settle_steps if settle is None else settle, reach,
        )  # fmt: skip

    def start_track(self, skill: str, tau: float, start: Transform, frame: int = 0) -> Track:
        """Return the track that starts at ``skill``'s ``frame`` (reset), placed at ``start``.

        The robot starts inside the commanded skill, so the track counts as in T from step 0.
        """
        node = self.graph.frame_node(skill, frame)
        plan = Plan(node, PlannedPath((Segment("skill", node, node),), (), 0.0, True))
        return self._layout(plan, target_prefix(self.graph, skill, tau), start, 0.0, reach=0)
