"""SchedulerCfg: the one documented set of online-scheduling thresholds (layer: scheduler).

Distances are the paper's state distance d between local pose-velocity features (graph
``features.py``): an L1 sum of joint positions (rad), joint velocities (rad/s) and tracked
body positions in the heading frame (m), each times its GraphCfg scale (1 by default).

How the defaults of A and B were measured (built-in library, 7 skills, 2653 frames, default
GraphCfg, ``build_graph``; reproduce with ``benchmarks/bench_scheduler.py --thresholds``):

- consecutive frames of one skill: p50 0.45, p99 2.48, max 2.54 (kungfu's fastest strikes);
  5 frames apart (the tracker lagging 0.1 s): p50 2.2, p90 7.4, p99 11.9;
- per-joint tracking error as i.i.d. Gaussian noise on q / qdot (sigma 0.02 rad, 0.2 rad/s):
  p50 5.1, p99 6.7; (0.05 rad, 0.5 rad/s): p50 12.7, p99 16.7;
- nearest frame of another skill: p50 4.1, p90 15.8; cross-skill graph hops (height-gated):
  p50 6.6, p90 20.8, max 30.1;
- lying (root z < 0.2 m, 607 frames) vs standing (root z > 0.65 m, 1538 frames):
  min 15.07, median 23.6; lie_down's last frame vs stand's first: 15.27 (q 4.2 + p 11.1, qdot 0);
- every standing skill ends exactly on its first frame (d(last, first) = 0.00), so a loop at
  the end of walk or dance is a direct attach to frame 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal, get_args

from switch_app.graph.planners import PlannerCfg

WindowTrigger = Literal["drift", "command", "approaching_end"]
"""Triggers ``SchedulerCfg.drift_window_triggers`` may name (replans with a tracked frame)."""
WINDOW_TRIGGERS: tuple[str, ...] = get_args(WindowTrigger)


@dataclass(frozen=True)
class SchedulerCfg:
    """Online scheduler settings: entry thresholds, triggers, e-stop and recovery."""

    A: float = 6.0
    """Attach threshold on sim (d units). A state within A of a frame lies in its region of
    attraction: the scheduler attaches directly (no jump when that frame is the one being
    tracked), and tracking error rising above A triggers a replan. 6 covers a 0.02 rad /
    0.2 rad/s per-joint error (p90 5.9) and two steps of lag on the fastest skill (2 x 2.54)."""
    B: float = 14.0
    """Defer / e-stop threshold on sim (d units): tracking error >= B, or no entry candidate
    below B, enters the e-stop. 14 lies below the smallest lying-vs-standing distance (15.07),
    so a robot lying still while its reference stands (or the reverse) always trips it, and
    above a 0.1 s tracking lag (p99 11.9)."""
    tau: float = 0.2
    """Target set T_cmd = the first tau fraction of the commanded skill's frames (>= 1 frame).
    Overrides ``planner_cfg.target_fraction``."""
    k: int = 8
    """Top-k entry candidates taken from the entry index; the frame being tracked and the
    nearest frame of the target set are always added. Overrides ``planner_cfg.top_k``."""
    lambda_cost: float = 1.0
    """lambda_cost in J(v) = lambda_cost * c(x, v) + V*(v) (per d unit; V* only for the
    Graph-Search planner). Overrides ``planner_cfg.cost_weight``. lambda_sw, the cost of a
    cross-skill hop, belongs to the graph: ``GraphCfg.switch_penalty`` (part of its cache key)."""
    planner: str = "graph"
    """Planner at start: ``graph`` (Graph-Search) or ``nn`` (Nearest-Neighbour); switchable at
    runtime with ``OnlineScheduler.set_planner``."""
    planner_cfg: PlannerCfg = field(default_factory=PlannerCfg)
    """Entry-index, path-length, NN lookahead and V* cache settings (tau, k, lambda_cost above
    take precedence)."""
    initial_skill: str = "stand"
    """Skill commanded after ``reset``; the reference starts at its frame 0."""
    end_margin: int = 10
    """Steps before the end of the installed reference at which it replans (policy steps;
    10 = 0.2 s at 50 fps)."""
    loop_tags: tuple[str, ...] = ("idle", "locomotion", "expressive")
    """Skills with one of these clip tags loop: near their end the scheduler plans back to
    their own prefix. Built-in: stand, walk and dance loop."""
    loop_skills: tuple[str, ...] = ()
    """Further skills, by name, that loop (for libraries without tags)."""
    replan_cooldown_s: float = 0.5
    """Least time between two automatic replans (approaching end, drift), s."""
    drift_replan: bool = True
    """Replan when sim rises above A (the paper's 'sim crosses A' trigger)."""
    drift_lag_s: float = 0.0
    """A drift is not replanned while a frame tracked in the last this many seconds (same
    clip) is nearer the robot than the tracked frame, and below B: a lag, not a drift, so
    the reference goes on leading the robot, as in training, where it never waits. 0: off
    (every crossing of A replans, the paper's rule). A robot lagging a slow motion is nearer
    the frames it has not left than the one tracked, so each drift replan pulls the reference
    back to it: started on get_up's seat (frames 500 and 530), v29 and v42 (session 15) sat
    there for 4 s while drift replans attached them to get_up 513, 506, 553, 509 or
    lie_down's seat every second; with 2 s here both rose to standing, about 1 s behind.
    Off by default because it helps one policy and costs the other on session 15's 44
    lie_down trials: v42 25 -> 37 of 44, v29 41 -> 37 (the reference led a robot that sat
    early in lie_down's squat into e-stops)."""
    drift_window_s: float | None = 1.0
    """Drift replans (and the other ``drift_window_triggers``: command replans by default)
    enter only frames of the tracked skill within this many seconds of the tracked frame (and
    from there plan on as usual); only when none of those is below B do they look at every
    frame. None: every frame, for every trigger (the paper's rule). The policy is trained on
    references that play on and never jump, and a drift replan re-enters the reference at
    the frame nearest the robot's state, placed on its root, often another skill's or one 2-6
    s further on: lie_down 56 -> 163, walk 90 -> 397, kick 48 -> 280. Without drift replans
    19 of v66's 45 failed level trials (seeds 0-4) pass, but 10 others fail on seeds 0-1
    (284 -> 279 of 300); with a 1 s window 13 of the 45 pass and 8 of those 10 still do
    (windows of 0, 0.25, 0.5 s: 19 / 16 / 14 pass, 0 / 4 / 7 still do). On seeds it was not
    chosen on, 5-9, v66 passed 710 of 750 level trials with the 1 s window and 694 without
    it (None), more on each of the five seeds (session 28)."""
    drift_window_triggers: tuple[WindowTrigger, ...] = ("drift", "command")
    """Triggers whose entry ``drift_window_s`` limits: ``drift``, ``command``,
    ``approaching_end``. A command replan re-enters the reference at the frame nearest the
    robot's state too, and from there plans to the commanded skill; J's V* pulls that entry
    into the target skill when any of its frames is near (commanded kick mid-walk: kick
    0-24), a jump the policy never saw in training. With ``command`` here the entry stays
    within the window of the tracked frame (if any such frame is below B) and the path
    reaches the new skill over the graph's hops and buffers, as trained. v66, level trials
    of seeds 0-9: 1448 of 1500 with ``("drift", "command")``, 1421 with ``("drift",)``, more
    on every seed; its pushes (seeds 7-8) had the same outcomes (session 29)."""
    stall_replans: int = 3
    """A robot is stalled when this many drift replans in a row attach it within
    ``stall_frames`` of the previous one's entry, in the same skill; while stalled, drift
    replans wait as ``drift_lag_s`` does with ``stall_lag_s`` (the reference leads), until the
    reference plays on into another skill, a replan of another kind or a drift entry
    elsewhere. 0: off (the paper's rule). The shipped policy, pushed 500 N from the left
    during kick, fell, got up as far as get_up's seat and sat there for 25 s and more while
    drift replans put it back on get_up frames 130-133 every 0.7 s; with the gate it stood
    and resumed the kick 20 s after the push (session 23). A gate, not ``drift_lag_s`` for
    all, because that one costs lie_down trials. With 3, the shipped policy's level trials
    of seeds 3 and 4 and its pushes of seeds 7 and 8 had the same outcomes as without it
    (session 23)."""
    stall_frames: int = 25
    """Entries of two drift replans this near (frames, same skill) are the same place."""
    stall_lag_s: float = 2.0
    """``drift_lag_s`` while stalled, s."""
    diverge_ticks: int = 3
    """Consecutive checks with sim >= B before the e-stop (3 = 0.06 s at 50 Hz): a single
    impact spike in joint velocity does not stop the robot; a fall takes ~0.5 s."""
    settle_steps: int = 25
    """After a buffer chain (or an entry gap) of distance d, the thresholds A and B are raised
    by d, decaying linearly to 0 over this many steps (0.5 s at 50 fps): the tracker needs
    time to close a planned gap."""
    recovery_settle_steps: int = 25
    """``settle_steps`` for a recovery's entry gap: a damped robot lying still closes a gap of
    d 25 (typical after a fall) slower than a standing one closes a buffer's. With 25 a
    robot entered into roll_over's 1.5 s hold face down, limbs under it, was still 16-25 away
    when the allowance ran out, and the drift replan, limited to B, e-stopped it again
    (``no_entry``) within 0.2 s, 12-16 times per face-down landing (session 21); 75 lets the
    gap close over the hold."""
    sim_joint_vel_weight: float = 0.1
    """Weight of the joint-velocity term in the scheduler's distance: the tracking sim (drift
    replan, divergence e-stop) and the entry check (attach below A, no entry at or above B).
    The graph's edges and V* keep the paper's d. Measured 3 ticks after starting exactly on
    the reference: an early policy's d was 15-23 on stand/walk/kick, almost all joint velocity
    (pose terms 0.7-1.0), so plain d e-stopped a robot that tracked well; lying vs standing
    stays >= 15 (velocity 0), so a fall still trips B. Session 2: with the entry check still
    on plain d, a policy walking at E_mpbpe 0.07 m drifted to sim 6.05 > A, the replan found
    no entry under 14 by plain d and e-stopped it ("no_entry"), and the damped robot fell:
    both now use this one weighted distance."""
    track_check_every: int = 1
    """Compute sim (robot FK + distance) every this many ticks; triggers always compute it."""
    stationary_ang_vel: float = 0.3
    """E-stop exit: root angular speed below this (rad/s, norm of qvel[3:6])."""
    stationary_lin_vel: float = 0.2
    """E-stop exit: root linear speed below this (m/s, norm of qvel[0:3])."""
    stationary_joint_vel: float = 0.5
    """E-stop exit: every joint speed below this (rad/s, max |qvel[6:]|)."""
    stationary_hold_s: float = 0.5
    """E-stop exit: the robot must stay stationary this long, s."""
    estop_min_s: float = 1.0
    """Least damping time of an e-stop, s."""
    recovery_skill: str = "get_up"
    """Skill whose prefix is T_rec, the NN planner's first-stage recovery target; when it is
    not in the library the first skill tagged ``recovery`` is used (built-in: get_up)."""
    recovery_max_entry: float = 40.0
    """Entry distance accepted when planning recovery from a stationary state (d units),
    instead of B. 30 until session 9, the largest gap a graph hop bridges with buffers
    (built-in max 30.1). With ``max_entry_tilt_gap`` a robot that fell back from sitting,
    legs bent, meets its nearest lying frames at 31-36 (the seated ones it matched before
    are 23 away); get_up's first 1.5 s lie still for a damped robot to lay its limbs out."""
    recovery_headings: tuple[float, ...] = (0.0, 0.5 * math.pi, math.pi, -0.5 * math.pi)
    """Heading offsets (rad) a recovery entry tries; the one whose nearest entry is closest
    wins, and the reference is laid on the robot turned by it. A robot on its side or front
    matches the library's lying-on-the-back frames only with its long axis along theirs,
    which its heading (the direction it faced before it tipped) does not give: measured after
    500 N pushes (session 5), side and front landings met get_up's reference 70-100 and
    140-180 deg away from their own long axis."""
    max_entry_tilt_gap: float | None = 1.0
    """Entry gate on the root's tilt: frames whose gravity direction in the root frame (a unit
    vector) differs from the robot's by more than this are not eligible entries, as frames
    whose root height differs by more than ``GraphCfg.max_root_height_gap`` are not. 1.0
    (about 60 deg) is the training env's ``TerminationCfg.anchor_tilt_threshold``: the policy
    never tracks a reference further tilted than that from its own torso. d sees tilt only
    through the body positions, and a robot that fell back from sitting lies with its legs
    still bent: its nearest frames (d 23) were get_up's sitting ones (34 deg tilt against the
    robot's 110), so each recovery put it on a sitting reference it could not follow and it
    was e-stopped again, 5-15 times per failed level trial (session 9). The gate gives way
    when no frame passes it below the entry limit: the library has no frame lying on a side
    or the front, and without the fallback such a robot would stay damped. None: off."""
    recovery_B: float | None = None
    """Divergence e-stop threshold while recovering (from a recovery's entry until the
    commanded skill is reached); None: ``B``. A face-down roll strays further from its
    reference than a get-up does: with B 20 for everything, v62 rolled and got up from 3 of 4
    face-down landings (seed 7; 1 of 7 with 14), but lying robots then attached to standing
    frames and the back landings fell to 8 of 20 (session 21)."""
    recovery_B_skills: tuple[str, ...] = ()
    """Skills whose reference frames ``recovery_B`` applies in (empty: all). With 24 in every
    skill the back landings' get-ups fell from 13 of 19 to 8 (seed 7): a failing get_up is
    better stopped and entered again."""
    recovery_still_joint_vel: float | None = None
    """Recovery entry gate: only frames whose every joint moves slower than this (rad/s) for
    0.5 s are eligible, as the robot itself is at rest when a recovery starts (stationary
    e-stop exit).
    A robot damped face down is nearest to roll_over's prop (frames 128-200, d 25), enters
    there, cannot follow a reference already under way and is e-stopped again, 12-16 times
    per face-down landing (session 21). Falls back to every frame when no still one is under
    the entry limit. None: off."""
    recovery_rewind_still: float = 0.0
    """Recovery entries that land in a still stretch of the reference (every joint within
    this many rad of the entry frame's, the root within 2 cm) move back to the stretch's first
    frame, so a damped robot gets the whole hold to lay its limbs out. The planner breaks ties
    between near-identical still frames by the shorter path, which is the last one: after 500
    N pushes it entered roll_over's 1.5 s hold at its last frames, the prop began at once and
    the robot was e-stopped 12-16 times per face-down landing (session 21). 0: off."""
    max_events: int = 1000
    """Events kept between two ``drain_events`` calls (oldest dropped)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.A < self.B:
            raise ValueError(f"need 0 <= A < B (got A={self.A}, B={self.B})")
        if not 0.0 < self.tau <= 1.0 or self.k < 1 or self.lambda_cost < 0:
            raise ValueError("need 0 < tau <= 1, k >= 1 and lambda_cost >= 0")
        if self.stall_replans < 0 or self.stall_frames < 0 or self.stall_lag_s < 0:
            raise ValueError(
                "need stall_replans, stall_frames, stall_lag_s >= 0 (got "
                f"{self.stall_replans}, {self.stall_frames}, {self.stall_lag_s})"
            )
        if self.drift_lag_s < 0:
            raise ValueError(f"need drift_lag_s >= 0 (got {self.drift_lag_s})")
        if self.drift_window_s is not None and self.drift_window_s < 0:
            raise ValueError(f"need drift_window_s >= 0 or None (got {self.drift_window_s})")
        bad = set(self.drift_window_triggers) - set(WINDOW_TRIGGERS)
        if bad:
            raise ValueError(
                f"drift_window_triggers: unknown trigger(s) {sorted(bad)}; "
                f"expected some of {WINDOW_TRIGGERS}"
            )
        if self.recovery_B is not None and self.recovery_B <= self.A:
            raise ValueError(f"need recovery_B > A (got {self.recovery_B}, A={self.A})")
        if self.recovery_rewind_still < 0:
            raise ValueError(f"need recovery_rewind_still >= 0 (got {self.recovery_rewind_still})")
        if self.end_margin < 0 or self.diverge_ticks < 1 or self.track_check_every < 1:
            raise ValueError("need end_margin >= 0, diverge_ticks >= 1, track_check_every >= 1")

    def check_skills(self, skill_names: tuple[str, ...]) -> None:
        """Raise ValueError, naming the setting, for a skill name the library lacks.

        The scheduler runs it on its graph; ``switch eval`` runs it before any worker starts,
        so a typo is one line, not a traceback per worker.
        """
        have = f"have {list(skill_names)}"
        if self.initial_skill not in skill_names:
            raise ValueError(f"scheduler.initial_skill: no skill '{self.initial_skill}'; {have}")
        missing = [n for n in self.recovery_B_skills if n not in skill_names]
        if missing:
            raise ValueError(f"scheduler.recovery_B_skills: unknown skills {missing}; {have}")


def make_planner_cfg(cfg: SchedulerCfg) -> PlannerCfg:
    """Return the PlannerCfg the scheduler's planners use (tau, k, lambda_cost applied)."""
    return replace(
        cfg.planner_cfg, target_fraction=cfg.tau, top_k=cfg.k, cost_weight=cfg.lambda_cost
    )
