"""OnlineScheduler: the deployment ReferenceSource that plans on the skill graph (layer: scheduler).

Paper Sec. III-C. The runtime calls, once per policy tick, ``observe(qpos, qvel, t)`` then
``step()`` and reads ``current()``; ``damping`` tells it to replace the policy by a damping
controller (e-stop). The planner runs on four triggers: initialisation (the first observe
after ``reset``), a commanded skill, approaching the end of the installed reference, and sim
crossing A (drift replan) or B (e-stop). sim is the distance d between the robot's features
and the tracked frame's (a buffer step's target); during a buffer chain of gap d, and for
``settle_steps`` after it, A and B are raised by d (decaying) since the gap is planned.

On a trigger the entry check (``entry.py``) picks candidates and the planner
(Graph-Search: J = lambda_cost c + V*, NN: nearest) returns a path to T = T_cmd, the commanded
skill's prefix; it is laid out as a :class:`Track` and replayed. Once in T the reference runs
on to the skill's end, where looping skills plan back to their prefix and the others hold their
last frame (velocities zeroed), so ``finished()`` is always False. A new entry other than
the tracked frame is placed on the robot's measured root (xy + yaw), and every hop is aligned
onto the previous frame. Commands and automatic triggers wait while a buffer chain plays
(at most ``GraphCfg.max_buffer_nodes`` steps); the e-stop check does not.

Problem B: the e-stop damps until the robot is stationary (``safety.py``), then plans from the
measured state to the same T_cmd (entry accepted up to ``recovery_max_entry``). Graph-Search
routes through get_up by itself; NN, when it cannot reach T_cmd, plans first to T_rec (the
recovery skill's prefix) and replans to T_cmd once there.
"""

from __future__ import annotations

import dataclasses
import threading
from collections import deque

import numpy as np

from switch_app.graph.features import StateFeaturizer, feature_distance, feature_weights
from switch_app.graph.planners import PLANNERS, TargetSet, target_prefix
from switch_app.graph.skill_graph import SkillGraph
from switch_app.reference.frame import FrameTable, ReferenceFrame, yaw_of
from switch_app.scheduler.config import SchedulerCfg
from switch_app.scheduler.intents import EStop, Intent, Release, RequestSkill, SetPlanner
from switch_app.scheduler.planning import EntryPlanner, PlanRequest
from switch_app.scheduler.player import TrackPlayer
from switch_app.scheduler.safety import EStopState
from switch_app.scheduler.track import IDENTITY, Track, align_to_pose, describe_track
from switch_app.sim.state import gravity_b

MODES = ("tracking", "transitioning", "buffer", "estop", "recovering")
"""Values of :attr:`OnlineScheduler.mode`."""
AUTO_TRIGGERS = ("approaching_end", "drift")
"""Triggers rate-limited by ``replan_cooldown_s``."""


def check_compatible(graph: SkillGraph, table: FrameTable, featurizer: StateFeaturizer) -> None:
    """Raise ValueError unless graph frame nodes are table frame ids and features match d."""
    if graph.skill_names != table.library.skill_names or not np.array_equal(
        graph.skill_offsets[:-1], table.skill_start
    ):
        raise ValueError("graph and frame table come from different libraries")
    scales = ("joint_pos_scale", "joint_vel_scale", "body_pos_scale")
    if any(getattr(graph.cfg, s) != getattr(featurizer.cfg, s) for s in scales):
        raise ValueError("featurizer and graph use different feature scales")


def checked_planner(name: str) -> str:
    """Return ``name`` if it is a registered planner, else raise KeyError."""
    if name not in PLANNERS:
        raise KeyError(f"unknown planner '{name}' (have {sorted(PLANNERS)})")
    return name


class OnlineScheduler:
    """ReferenceSource (num_envs = 1) driven by the skill graph, user intents and safety."""

    num_envs: int = 1

    def __init__(
        self,
        graph: SkillGraph,
        table: FrameTable,
        featurizer: StateFeaturizer,
        cfg: SchedulerCfg | None = None,
    ) -> None:
        cfg = cfg or SchedulerCfg()
        check_compatible(graph, table, featurizer)
        cfg.check_skills(graph.skill_names)
        self.graph, self.table, self.featurizer, self.cfg = graph, table, featurizer, cfg
        self.weights = feature_weights(graph.features.shape[1], cfg.sim_joint_vel_weight)
        """Feature weights of the scheduler's distance: the paper's d with the joint-velocity
        block scaled by ``sim_joint_vel_weight``. One distance for the tracking measure sim
        and for the entry check, so a drift replan (sim > A) cannot find every entry beyond B
        by a stricter measure and e-stop a robot that tracks."""
        self.planning = EntryPlanner(graph, table, cfg, self.weights)
        wide = [graph.skill_index(name) for name in cfg.recovery_B_skills]
        self._recovery_B_frames = np.isin(graph.frame_skill, wide) if wide else None
        """(F,) frames whose reference takes ``recovery_B`` while recovering (None: all)."""
        self._planner = checked_planner(cfg.planner)
        self._events: deque[dict] = deque(maxlen=cfg.max_events)
        self._intents: list[Intent] = []
        self._lock = threading.Lock()
        self._estop_requested = False
        self._t, self._tick, self._latency_ms = 0.0, 0, 0.0
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._heading_offset = 0.0
        """Heading offset (rad) the last installed plan was laid on the robot with."""
        self._x_offset = 0.0
        """Heading offset (rad) the last ``_measure`` read the robot's body positions with."""
        self._start: tuple[str, int] | None = None
        self.reset(np.zeros(1, np.int64))

    # ---- ReferenceSource ---------------------------------------------------------------------
    def reset(self, env_ids: np.ndarray | None = None) -> None:
        """Restart at the initial skill's frame 0 (on the last observed root), or at ``start_at``.

        The first ``observe`` after a plain reset runs the initialisation trigger, an entry
        check from the measured state; after ``start_at`` it is skipped (see there).
        """
        cfg = self.cfg
        placed, self._start = self._start, None  # a start_at() position, used once
        skill, frame = placed or (cfg.initial_skill, 0)
        self._set_target(skill)
        self._stage: TargetSet | None = None
        self._estop: EStopState | None = None
        self._recovering, self._sim, self._next_auto = False, 0.0, -np.inf
        self._stall: tuple[int, tuple[str, int] | None] = (0, None)
        """Drift replans in a row that attached near the previous one, and the last entry."""
        start = IDENTITY
        if self._last is not None and placed is None:
            node, qpos = self.graph.frame_node(skill, 0), self._last[0]
            start = align_to_pose(self.table, node, qpos[:2], float(yaw_of(qpos[3:7])))
        track = self.planning.start_track(skill, cfg.tau, start, frame)
        self.player = TrackPlayer(self.table, track)
        self._install(track, "reset", "attach", 0.0)
        self._pending: str | None = "init" if placed is None else None

    def start_at(self, skill: str, frame: int = 0) -> None:
        """Make the next ``reset`` start on ``skill``'s frame ``frame`` (evaluation hook).

        That reset places the reference in library coordinates and skips the initialisation
        entry check (the env puts the robot exactly on the reference), so the reference
        plays on from there with ``skill`` commanded.
        """
        self.graph.frame_node(skill, frame)  # raises on an unknown skill or frame
        self._start = (skill, int(frame))

    def step(self) -> None:
        """Advance one policy step along the installed track (held during an e-stop)."""
        if self._estop is not None:
            return
        self.player.advance()
        self._check_reached()
        if self.player.holding and not self._held:
            self._held = True
            self._emit("hold", skill=self._cmd)

    def current(self) -> ReferenceFrame:
        """Return the (1,) world-frame target of the current step."""
        return self.player.current()

    def ahead(self, steps: int) -> ReferenceFrame:
        """Return the (1,) target ``steps`` steps on along the installed track.

        During an e-stop the reference is held, so what lies ahead is the current target.
        """
        return self.current() if self._estop is not None else self.player.ahead(steps)

    def finished(self) -> np.ndarray:
        """Return [False]: the scheduler always keeps a reference alive."""
        return np.zeros(1, bool)

    # ---- intents -----------------------------------------------------------------------------
    def push(self, intent: Intent) -> None:
        """Queue an intent (any thread); it is applied at the next ``observe``."""
        with self._lock:
            self._intents.append(intent)
            self._estop_requested |= isinstance(intent, EStop)

    def command(self, skill: str) -> None:
        """Command a target skill (applied at the next observe)."""
        self.graph.skill_index(skill)
        self.push(RequestSkill(skill))

    def estop(self) -> None:
        """Request a user e-stop: damping until ``release()`` and stationarity."""
        self.push(EStop())

    def release(self) -> None:
        """Release a user e-stop; recovery follows once the robot is stationary."""
        self.push(Release())

    def set_planner(self, name: str) -> None:
        """Switch the planner (``graph`` or ``nn``) from the next plan on."""
        self.push(SetPlanner(checked_planner(name)))

    # ---- per-tick update ---------------------------------------------------------------------
    def observe(self, qpos: np.ndarray, qvel: np.ndarray, t: float) -> None:
        """Take the measured state (qpos (36,), qvel (35,)) at time t (s); run the triggers."""
        self._t, self._tick = float(t), self._tick + 1
        self._last = (np.array(qpos, np.float64), np.array(qvel, np.float64))
        self._apply_intents()
        if self._estop is not None:
            return self._estop_tick()
        p, cfg = self.player, self.cfg
        near_end = (
            p.track.end != "hold" and p.steps_left <= cfg.end_margin and self._t >= self._next_auto
        )
        if not (self._pending or near_end or self._tick % cfg.track_check_every == 0):
            return None
        x = self._measure()
        self._end_stall_past_it()
        if self._pending != "init" and self._diverging():
            return None
        above = self._sim > cfg.A + p.allowance and not self._lagging(x)
        crossed, self._above_a = above and not self._above_a, above
        drift = crossed and cfg.drift_replan and self._t >= self._next_auto
        trigger = self._pending or ("approaching_end" if near_end else "drift" if drift else None)
        if trigger is None or (p.kappa > 0 and p.steps_left > 0):
            return None  # nothing to do, or wait for the buffer chain to end
        self._pending = None
        if trigger in AUTO_TRIGGERS:
            self._next_auto = self._t + cfg.replan_cooldown_s
            self._emit("replan", trigger=trigger, sim=self._sim)
        if not self._replan(trigger, x):
            self._enter_estop("no_entry")
        return None

    def _diverging(self) -> bool:
        """Return whether sim >= B (no replan then); e-stop after ``diverge_ticks`` checks."""
        b = self.cfg.B
        if self._recovering and self.cfg.recovery_B is not None:  # until the command's skill
            frames = self._recovery_B_frames
            if frames is None or frames[self.player.frame]:
                b = self.cfg.recovery_B
        if self._sim < b + self.player.allowance:
            self._diverge = 0
            return False
        self._diverge += 1
        if self._diverge >= self.cfg.diverge_ticks:
            self._enter_estop("tracking_diverged")
        return True

    def _lagging(self, x: np.ndarray) -> bool:
        """Whether the robot lags its reference (see ``SchedulerCfg.drift_lag_s``)."""
        p, g = self.player, self.graph
        lag = self.cfg.drift_lag_s
        if self.stalled:
            lag = max(lag, self.cfg.stall_lag_s)
        n = int(round(lag * self.table.library.fps))
        node = p.frame
        if n <= 0 or node >= g.num_frames:  # off, or on a buffer
            return False
        first = max(int(g.skill_offsets[g.frame_skill[node]]), node - n)
        if first >= node:
            return False
        d = feature_distance(g.features[first:node], x, self.weights)
        return bool(d.min() < min(self._sim, self.cfg.B + p.allowance))

    def _measure(self) -> np.ndarray:
        """Return the robot's features and update sim against the current target.

        While recovering, the body positions are read in the reference's heading frame, not
        the robot's own: a recovery entry may lay the reference turned against the robot's
        heading (``SchedulerCfg.recovery_headings``), and the robot's heading turns as it
        rolls onto its back. Otherwise (and whenever the robot follows its reference) the two
        agree and this is the paper's d.
        """
        self._x_offset = 0.0
        if self._recovering:
            ref_yaw = float(yaw_of(self.player.current().root_quat_w[0].astype(np.float64)))
            d = ref_yaw - float(yaw_of(self._last[0][3:7]))
            self._x_offset = float(np.arctan2(np.sin(d), np.cos(d)))
        x = self.featurizer(*self._last, heading_offset=self._x_offset)
        self._sim = float(feature_distance(self.graph.features[self.player.frame], x, self.weights))
        return x

    def _set_target(self, skill: str) -> None:
        """Command ``skill``: T_cmd is its first tau; ``_whole`` is all of it (drift replans)."""
        self._cmd, self._target = skill, target_prefix(self.graph, skill, self.cfg.tau)
        self._whole = target_prefix(self.graph, skill, 1.0)

    def _is_cmd_target(self, key: str) -> bool:
        return key in (self._target.key, self._whole.key)

    def _drift_target(self, trigger: str) -> TargetSet:
        """Return the set a replan aims for: T_rec (stage one), T_cmd, or all of the skill.

        All of the commanded skill for a drift replan while already on it: with T_cmd, a robot
        drifting on its walk was sent to walk's prefix through stand (paths rank by V* to
        T_cmd), i.e. the walk restarted instead of going on.
        """
        if self._stage is not None:
            return self._stage
        p = self.player
        on_cmd = self.graph.frame_skill[p.frame] == self.graph.skill_index(self._cmd)
        reached = p.track.reach >= 0 and p.i >= p.track.reach
        if trigger == "drift" and on_cmd and reached and self._is_cmd_target(p.track.target.key):
            return self._whole
        return self._target

    def _replan(self, trigger: str, x: np.ndarray) -> bool:
        """Plan for ``trigger`` and install the track; False when no entry is below the limit."""
        if trigger in ("command", "recovery_stage2"):
            self._stage = None
        fresh = trigger in ("init", "recovery")  # no reference to stay continuous with
        target = self._drift_target(trigger)
        qpos = self._last[0]
        gravity = gravity_b(qpos[None, 3:7])[0]
        res, latency = None, 0.0
        if trigger == "recovery":  # from rest: try each heading (a side or front landing)
            tries = [
                (o, self.featurizer(*self._last, heading_offset=o))
                for o in self.cfg.recovery_headings
            ]
        else:  # x as measured, in the heading _measure read it with
            tries = [(self._x_offset, x)]
        for offset, x_o in tries:
            req = PlanRequest(
                trigger=trigger,
                x=x_o,
                robot_xy=qpos[:2],
                robot_yaw=float(yaw_of(qpos[3:7])) + offset,
                robot_height=float(qpos[2]),
                robot_gravity=gravity,
                target=target,
                cmd_target=self._target,
                current=-1 if fresh else self.player.frame_node(self.graph.num_frames),
                current_transform=self.player.transform(),
                planner=self._planner,
                limit=self.cfg.recovery_max_entry if trigger == "recovery" else self.cfg.B,
            )
            tried = self.planning.plan(req)
            latency += tried.latency_ms
            if tried.track is not None and (
                res is None or tried.decision.similarity < res.decision.similarity
            ):
                res, self._heading_offset = tried, offset
        if res is None:
            return False
        res = dataclasses.replace(res, latency_ms=latency)
        if res.two_stage:
            self._stage = res.track.target
            self._emit("two_stage", recovery_target=self._stage.key, target=self._target.key)
        self.player.install(res.track)
        self._install(res.track, trigger, res.decision.kind, res.latency_ms)
        self._count_stall(trigger)
        return True

    @property
    def stalled(self) -> bool:
        """Whether drift replans keep attaching the robot to one place (see ``stall_replans``)."""
        return 0 < self.cfg.stall_replans <= self._stall[0]

    def _end_stall_past_it(self) -> None:
        """End a stall once the reference plays on into another skill (the robot followed)."""
        node, g = self.player.frame, self.graph
        if not self.stalled or node >= g.num_frames:
            return
        skill = g.skill_names[g.frame_skill[node]]
        if skill != self._stall[1][0]:
            self._stall = (0, None)
            self._emit("stall_ended", skill=skill)

    def _count_stall(self, trigger: str) -> None:
        entry = self._path_info.get("entry")
        if trigger != "drift" or not entry:
            self._stall = (0, None)
            return
        here = (entry["skill"], int(entry["frame"]))
        n, last = self._stall
        same = last is not None and last[0] == here[0]
        near = same and abs(last[1] - here[1]) <= self.cfg.stall_frames
        was = self.stalled
        self._stall = (n + 1 if near else 1, here)
        if self.stalled and not was:
            self._emit("stalled", skill=here[0], frame=here[1], replans=self._stall[0])

    def _install(self, track: Track, trigger: str, entry_check: str, latency_ms: float) -> None:
        self._announced = self._held = self._above_a = False
        self._diverge, self._latency_ms = 0, latency_ms
        info = {"trigger": trigger, "planner": self._planner, "entry_check": entry_check}
        self._path_info = {**info, "latency_ms": latency_ms, **describe_track(self.graph, track)}
        self._emit("path_installed", **self._path_info)
        self._check_reached()

    def _check_reached(self) -> None:
        tr = self.player.track
        if self._announced or tr.reach < 0 or self.player.i < tr.reach:
            return
        self._announced = True
        if self._stage is not None and tr.target.key == self._stage.key:
            self._stage, self._pending = None, "recovery_stage2"
            self._emit("stage_reached", target=tr.target.key)
            return
        self._emit("target_reached", target=tr.target.key)
        if self._recovering and self._is_cmd_target(tr.target.key):
            self._recovering = False
            self._emit("recovered", target=tr.target.key)

    # ---- e-stop --------------------------------------------------------------------------------
    def _enter_estop(self, reason: str, user: bool = False) -> None:
        self._estop = EStopState(self._t, reason, user)
        self._stage, self._recovering, self._pending, self._diverge = None, False, None, 0
        self._emit("estop", reason=reason, user=user, sim=self._sim)

    def _estop_tick(self) -> None:
        est = self._estop
        if not est.update(self._last[1], self._t, self.cfg):
            return
        x = self._measure()  # in the robot's own heading: nothing to recover along yet
        self._estop, self._recovering = None, True
        if self._replan("recovery", x):
            self._emit(
                "recovery_started",
                reason=est.reason,
                target=self._target.key,
                heading_offset=self._heading_offset,
            )
            return
        self._estop, self._recovering = est, False
        est.retry_at = self._t + self.cfg.replan_cooldown_s
        nearest = float(self.planning.index.query(x, 1).distance[0])
        self._emit("recovery_deferred", nearest=nearest, limit=self.cfg.recovery_max_entry)

    # ---- helpers -------------------------------------------------------------------------------
    def _apply_intents(self) -> None:
        with self._lock:
            intents, self._intents, self._estop_requested = self._intents, [], False
        for it in intents:
            if isinstance(it, RequestSkill):
                self._apply_command(it.skill)
            elif isinstance(it, EStop):
                if self._estop is None:
                    self._enter_estop("user", user=True)
                else:
                    self._estop.user, self._estop.released = True, False
            elif isinstance(it, Release) and self._estop is not None:
                self._estop.released = True
                self._emit("estop_released")
            elif isinstance(it, SetPlanner) and it.name != self._planner:
                self._planner, self._stage = it.name, None
                self._emit("planner_changed", planner=it.name)

    def _apply_command(self, skill: str) -> None:
        if skill == self._cmd and not self.player.holding:
            self._emit("switch_requested", skill=skill, ignored=True)
            return
        self._set_target(skill)
        self._emit("switch_requested", skill=skill, deferred=self._estop is not None)
        if self._estop is None:
            self._pending = "command"

    def _emit(self, kind: str, **details) -> None:
        self._events.append({"t": self._t, "type": kind, **details})

    # ---- read-only state -----------------------------------------------------------------------
    @property
    def damping(self) -> bool:
        """True while in e-stop (the runtime then overrides the policy with damping)."""
        return self._estop is not None or self._estop_requested

    @property
    def mode(self) -> str:
        """One of :data:`MODES`."""
        p = self.player
        if self.damping:
            return "estop"
        if p.kappa > 0:
            return "buffer"
        if self._recovering:
            return "recovering"
        reached = p.track.reach >= 0 and p.i >= p.track.reach
        on_cmd = self._is_cmd_target(p.track.target.key)
        return "tracking" if reached and on_cmd else "transitioning"

    def snapshot(self) -> dict:
        """Return plain data for UI/logging (mode, current frame, targets, sim, path, latency)."""
        p = self.player
        return {
            "t": self._t,
            "mode": self.mode,
            "damping": self.damping,
            "planner": self._planner,
            "commanded_skill": self._cmd,
            "target": {"key": self._target.key, "frames": (0, len(self._target.nodes) - 1)},
            "stage_target": None if self._stage is None else self._stage.key,
            "sim": self._sim,
            "stalled": self.stalled,
            "A": self.cfg.A,
            "B": self.cfg.B,
            "current": p.describe(self.graph),
            "path": self._path_info,
            "plan_latency_ms": self._latency_ms,
            "estop": None if self._estop is None else self._estop.summary(self._t),
        }

    def drain_events(self) -> list[dict]:
        """Return and clear the events since the last call (oldest first)."""
        out = []
        while self._events:  # popleft is atomic: safe against a concurrent _emit
            out.append(self._events.popleft())
        return out
