"""Run evaluation trials on the Runtime: scripted skill commands, pushes, recording (layer: eval).

One trial = one :class:`TrialPlan` on a :class:`Runtime`: the robot and the reference start on
(start_skill, start_frame), the robot settles for ``settle_s``, then the targets are commanded
through the scheduler one after the other. A target counts as *reached* at the first tick
where the scheduler reports mode ``tracking`` on it (the reference entered T_cmd, the
target's first tau of frames, outside buffers and e-stops); the next target is commanded
``hold_s`` later, or at the command's deadline when the target is never reached: ``timeout_s``
after the command, or, when the path the scheduler planned for the command needs longer
(standing to get_up's lying prefix goes through the 14 s lie_down), that path's time to the
target plus ``reach_slack_s``.
Every tick records robot and reference keypoints, joints and the weighted reward for
``metrics``.

*Imitation* frames (the paper's "at any point during imitation", where the 0.5 m failure
rule and the metrics apply) are, by default, all frames of the trial up to its failure,
e-stop damping included. Excluding damping (``exclude_estop``) sounds natural, since the
policy is overridden there, but the scheduler's e-stop (sim >= B for ``diverge_ticks``) trips
early in a fall, before E_mpbpe reaches 0.5 m (seen in zero-residual runs on the built-in
skills), so a fall would then rarely fail a trial.

Trials run in parallel with one Runtime per worker process and a single thread per worker.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from switch_app.eval import metrics
from switch_app.eval.levels import TrialPlan
from switch_app.graph.config import GraphCfg
from switch_app.scheduler.config import SchedulerCfg


@dataclass(frozen=True)
class TrialCfg:
    """Timing and thresholds of one trial."""

    settle_s: float = 0.5
    """Time on the start state before the first command, s."""
    hold_s: float = 2.0
    """Time a reached target is held before the next command, s."""
    timeout_s: float = 10.0
    """Time after a command at which an unreached target counts as missed, s (at least)."""
    reach_slack_s: float = 3.0
    """A command whose planned path reaches the target later than ``timeout_s`` gets that
    path's time to the target plus this, s. With the fixed 10 s, every standing -> get_up
    command was missed by construction (its path lies down through lie_down first, 14 s),
    5 of the 16 failed level trials of the session-4 policy."""
    max_timeout_s: float = 40.0
    """Upper bound of a command's deadline after it, s."""
    fail_threshold: float = metrics.FAIL_THRESHOLD
    """E_mpbpe during imitation above which the trial fails, m (paper: 0.5)."""
    stop_on_failure: bool = True
    """End a level trial at its failure (as the training env terminates there)."""
    exclude_estop: bool = False
    """Leave e-stop damping frames out of 'imitation' (failure rule and metrics); off by
    default, see the module docstring."""
    fall_height: float = 0.4
    """A fall: the root drops below this height, m (the G1 stands at 0.76), while the
    reference root is more than ``TerminationCfg.root_height_threshold`` higher (so lying
    down on purpose is not a fall)."""
    resume_threshold: float = 0.25
    """E_mpbpe below which the robot counts as tracking again after an e-stop or push, m."""
    resume_hold_s: float = 1.0
    """How long that must last to count as a recovery, s."""
    recovery_horizon_s: float = 20.0
    """Push-recovery scenario: time simulated after the push, s."""
    landed_after_s: float = 1.0
    """How long after a fall starts the pose it landed in is read, s."""
    stood_height: float = 0.6
    """After a fall, the robot has stood up again once its root stays above this, m."""
    series_trials: int = 3
    """Keep the per-tick error series of the first this many trials per level (plots)."""


@dataclass
class TrialResult:
    """Outcome of one trial (JSON-able through ``to_dict``)."""

    policy: str
    mode: str
    """``scheduler`` or ``none`` (push-recovery without the scheduler's recovery)."""
    plan: TrialPlan
    success: bool
    """Every target reached and no failure."""
    failed_at: float | None
    """Time of the first imitation frame with E_mpbpe > fail_threshold, s."""
    reached: tuple[bool, ...]
    time_to_reach: tuple[float | None, ...]
    """Per target: command -> reached, s (None: missed, or cut by a failure)."""
    sums: dict[str, tuple[float, int]]
    """Pooled (sum, count) of NR and each error (``metrics.trace_sums``)."""
    falls: int
    estops: int
    recoveries: int
    recovery_times: tuple[float, ...]
    """Per recovery: e-stop start -> tracking resumed, s."""
    resume_time: float | None
    """Push-recovery scenario: push start -> tracking resumed, s (None: never)."""
    landed: str | None
    """How the first fall ended: ``back``, ``front`` or ``side`` (None: no fall). The built-in
    get_up starts lying on the back, so only a robot that lands there can follow it up."""
    stood_up: bool
    """After the first fall, the root rose above ``stood_height`` for ``resume_hold_s``."""
    duration: float
    """Simulated time, s."""
    marks: list[tuple[float, str, str]] = field(default_factory=list)
    """(t, kind, label): command, reached, push, estop, failed."""
    series: dict[str, list[float]] | None = None
    """Per-tick t, mpbpe, g_mpbpe (only for the first trials of a level)."""
    paths: list[tuple[float, str, str]] = field(default_factory=list)
    """(t, trigger, path) of every path the scheduler installed, and (t, ``estop``, reason)
    of its e-stops: what to read when tracing a failed trial (``path_summary``)."""
    estop_entries: list[tuple[float, str | None, int | None]] = field(default_factory=list)
    """(t, skill, frame) per e-stop: the entry of the last path installed before it, where
    the scheduler put the reference the robot then lost (None, None: no path yet). Session
    38 read from these that most push e-stops follow get_up entries at frames 100-149, past
    its lying hold (``report.estops_by_entry``)."""
    swings: dict[str, tuple[int, int]] = field(default_factory=dict)
    """Reference skill -> (frames the robot's foot was off the floor, frames) over the
    reference's foot swings (``metrics.swing_air``): imitation frames up to the failure,
    under a raised reference (root above ``TerminationCfg.sink_min_ref_height``), outside
    e-stops."""

    def to_dict(self) -> dict:
        """Return a JSON-able dict (the plan inlined)."""
        return asdict(self)


# --- recording ----------------------------------------------------------------------------------
class Recorder:
    """Per-tick arrays of one trial, read from the env right after each tick."""

    FIELDS = (
        "robot_body_pos_w ref_body_pos_w robot_root_pos_w robot_root_quat_w ref_root_pos_w "
        "ref_root_quat_w robot_joint_pos ref_joint_pos reward imitating"
    ).split()

    def __init__(self, exclude_estop: bool = False) -> None:
        self.exclude_estop = exclude_estop
        """Damping frames do not count as imitation."""
        extra = (
            *("t", "skill", "kappa", "damping", "mpbpe", "g_mpbpe"),
            *("ref_foot_air", "robot_foot_air"),
        )
        self.rows: dict[str, list] = {k: [] for k in (*self.FIELDS, *extra)}
        self.paths: list[tuple[float, str, str]] = []
        """Scheduler plans and e-stops, see ``TrialResult.paths``."""
        self.estop_entries: list[tuple[float, str | None, int | None]] = []
        """See ``TrialResult.estop_entries``."""
        self._entry: tuple[str | None, int | None] = (None, None)

    def add(self, runtime, snap: dict) -> None:
        """Append the state after ``runtime.tick()`` returned ``snap``."""
        robot, ref = runtime.env.robot_state(), runtime.env.source.current()
        damping = bool(runtime.scheduler.damping)
        row = {
            "robot_body_pos_w": robot.body_pos_w[0],
            "ref_body_pos_w": ref.body_pos_w[0],
            "robot_root_pos_w": robot.root_pos_w[0],
            "robot_root_quat_w": robot.root_quat_w[0],
            "ref_root_pos_w": ref.root_pos_w[0],
            "ref_root_quat_w": ref.root_quat_w[0],
            "robot_joint_pos": robot.joint_pos[0],
            "ref_joint_pos": ref.joint_pos[0],
            "reward": runtime.last_reward,
            "imitating": not (damping and self.exclude_estop),
            "damping": damping,
            "t": snap["t"],
            "skill": snap["ref_skill"],
            "kappa": snap["kappa"],
            "mpbpe": snap["errors"]["mpbpe"],
            "g_mpbpe": snap["errors"]["g_mpbpe"],
            "ref_foot_air": ~np.asarray(ref.contact[0], dtype=bool),
            "robot_foot_air": ~np.asarray(robot.foot_contact[0], dtype=bool),
        }
        for k, v in row.items():
            self.rows[k].append(np.array(v, copy=True) if isinstance(v, np.ndarray) else v)
        for ev in snap["events"]:
            if ev["type"] == "path_installed":
                self.paths.append((float(snap["t"]), ev["trigger"], path_summary(ev)))
                self._entry = (str(ev["entry"]["skill"]), int(ev["entry"]["frame"]))
            elif ev["type"] == "estop":
                self.paths.append((float(snap["t"]), "estop", str(ev.get("reason", ""))))
                self.estop_entries.append((float(snap["t"]), *self._entry))

    def trace(self) -> metrics.TrackingTrace:
        """Return the recorded trajectories as a TrackingTrace."""
        return metrics.TrackingTrace(**{k: np.asarray(self.rows[k]) for k in self.FIELDS})

    def array(self, key: str) -> np.ndarray:
        """Return one recorded per-tick column."""
        return np.asarray(self.rows[key])


def path_summary(event: dict) -> str:
    """One line for a ``path_installed`` event: entry (distance, check), then each segment.

    E.g. ``attach lie_down 41 (d 5.7) > lie_down 41-690``; a hop shows as the next segment.
    """
    e = event["entry"]
    head = f"{event['entry_check']} {e['skill']} {e['frame']} (d {e['distance']:.1f})"
    segs = [f"{k} {a}-{b}" if a != b else f"{k} {a}" for k, a, b in event["segments"]]
    return " > ".join([head, *segs])


# --- one trial ----------------------------------------------------------------------------------
def on_target(snap: dict, target: str) -> bool:
    """Tell whether the scheduler tracks ``target`` (reference in T_cmd, no buffer/e-stop)."""
    s = snap["scheduler"]
    return (
        s["mode"] == "tracking" and s["commanded_skill"] == target and snap["ref_skill"] == target
    )


def _push(runtime, plan_pushes: list, marks: list) -> None:
    """Submit every push whose start time has come."""
    from switch_app.eval.runtime import Push

    while plan_pushes and plan_pushes[0].t <= runtime.t + 1e-9:
        p = plan_pushes.pop(0)
        runtime.submit(Push(p.force, p.duration))
        marks.append((runtime.t, "push", f"{np.hypot(*p.force[:2]):.0f} N"))


def run_level_trial(runtime, plan: TrialPlan, cfg: TrialCfg, policy: str, keep: bool):
    """Run one level trial on ``runtime`` and return its TrialResult."""
    from switch_app.eval.runtime import SwitchSkill

    runtime.start_at(plan.start_skill, plan.start_frame)
    rec, marks, pushes = Recorder(cfg.exclude_estop), [], list(plan.pushes)
    n = len(plan.targets)
    reached, ttr = [False] * n, [None] * n
    k, t_cmd, t_next, fail = -1, 0.0, cfg.settle_s, None
    dt = runtime.env.cfg.dt
    steps = int(np.ceil((cfg.settle_s + n * (cfg.max_timeout_s + cfg.hold_s)) / dt))
    for _ in range(steps + 1):
        _push(runtime, pushes, marks)
        if runtime.t >= t_next - 1e-9:  # next command: after the hold or the timeout
            k += 1
            if k == n:
                break
            runtime.submit(SwitchSkill(plan.targets[k]))
            t_cmd, t_next = runtime.t, runtime.t + cfg.timeout_s
            marks.append((t_cmd, "command", plan.targets[k]))
        snap = runtime.tick()
        rec.add(runtime, snap)
        t = snap["t"]
        if k >= 0 and not reached[k]:
            t_next = _deadline(snap["events"], t_cmd, t_next, dt, cfg)
        if k >= 0 and not reached[k] and on_target(snap, plan.targets[k]):
            reached[k], ttr[k], t_next = True, t - t_cmd, t + cfg.hold_s
            marks.append((t, "reached", plan.targets[k]))
        err = snap["errors"]["mpbpe"]
        if fail is None and rec.rows["imitating"][-1] and err > cfg.fail_threshold:
            fail = len(rec.rows["t"]) - 1
            marks.append((t, "failed", f"{err:.2f} m"))
            if cfg.stop_on_failure:
                break
    return _result(
        runtime, rec, plan, cfg, (policy, "scheduler", keep), marks, (reached, ttr, fail)
    )


def _deadline(events: list[dict], t_cmd: float, t_next: float, dt: float, cfg: TrialCfg):
    """Return the command's deadline, moved later when its planned path needs longer."""
    for e in events:
        if e["type"] == "path_installed" and e["trigger"] == "command" and e["reach_steps"] >= 0:
            need = e["t"] - t_cmd + e["reach_steps"] * dt + cfg.reach_slack_s
            t_next = max(t_next, t_cmd + min(need, cfg.max_timeout_s))
    return t_next


def run_recovery_trial(runtime, plan: TrialPlan, cfg: TrialCfg, policy: str, mode: str, keep):
    """Push-recovery trial: play ``plan.start_skill``, push once, measure the time to resume."""
    runtime.start_at(plan.start_skill, plan.start_frame)
    rec, marks, pushes = Recorder(cfg.exclude_estop), [], list(plan.pushes)
    dt = runtime.env.cfg.dt
    for _ in range(int(np.ceil((plan.pushes[0].t + cfg.recovery_horizon_s) / dt))):
        _push(runtime, pushes, marks)
        rec.add(runtime, runtime.tick())
    return _result(runtime, rec, plan, cfg, (policy, mode, keep), marks, ([], [], None))


def fallen(rec: Recorder, fall_height: float, height_threshold: float) -> np.ndarray:
    """(T,) bool: the robot is on the ground while its reference is not."""
    z, z_ref = rec.array("robot_root_pos_w")[:, 2], rec.array("ref_root_pos_w")[:, 2]
    return (z < fall_height) & (z_ref - z > height_threshold)


def _events(rec: Recorder, cfg: TrialCfg, fall_starts: np.ndarray, dt: float) -> dict:
    """Falls, e-stops and recoveries (e-stop start -> tracking resumed) of a recorded trial."""
    damping = rec.array("damping").astype(bool)
    estops = metrics.rising_edges(damping)
    ok = ~damping & (rec.array("mpbpe") < cfg.resume_threshold)
    hold = int(round(cfg.resume_hold_s / dt))
    times = []
    for s in estops:
        r = metrics.resume_index(ok, int(s), hold)
        if r is not None:
            times.append(float(r - s) * dt)
    return {
        "falls": len(fall_starts),
        "estops": len(estops),
        "recoveries": len(times),
        "recovery_times": tuple(times),
    }


def landing(quat_wxyz: np.ndarray) -> str:
    """Classify a lying root orientation: ``back`` (belly up), ``front`` or ``side``.

    Reads the z component of the pelvis' forward (x) axis, ``2 (x z - w y)``.
    """
    w, x, y, z = quat_wxyz
    up = 2.0 * (x * z - w * y)
    return "back" if up > 0.5 else "front" if up < -0.5 else "side"


def _landing(rec: Recorder, cfg: TrialCfg, fall_starts: np.ndarray, dt: float):
    """(landed, stood_up) of the first fall of a recorded trial."""
    if not len(fall_starts):
        return None, False
    quat = rec.array("robot_root_quat_w")
    i = min(int(fall_starts[0]) + int(round(cfg.landed_after_s / dt)), len(quat) - 1)
    up = rec.array("robot_root_pos_w")[:, 2] > cfg.stood_height
    stood = metrics.resume_index(up, i, int(round(cfg.resume_hold_s / dt))) is not None
    return landing(quat[i]), stood


def _resume_time(rec: Recorder, plan: TrialPlan, cfg: TrialCfg, dt: float) -> float | None:
    """Push-recovery: time from the push start until tracking ``start_skill`` well again."""
    if not plan.pushes or plan.targets:
        return None
    push = plan.pushes[0]
    t = rec.array("t")
    ok = ~rec.array("damping").astype(bool) & (rec.array("mpbpe") < cfg.resume_threshold)
    ok &= rec.array("skill") == plan.start_skill
    start = int(np.searchsorted(t, push.t + push.duration - 1e-9))
    r = metrics.resume_index(ok, start, int(round(cfg.resume_hold_s / dt)))
    return None if r is None else float(t[r] - push.t)


def _result(runtime, rec, plan, cfg, who, marks, outcome) -> TrialResult:
    """Reduce a recorded trial to its TrialResult."""
    policy, mode, keep = who
    reached, ttr, fail = outcome
    env_cfg = runtime.env.cfg
    t = rec.array("t")
    sums = metrics.trace_sums(rec.trace(), metrics.max_reward(env_cfg.reward), upto=fail)
    height = env_cfg.termination.root_height_threshold
    fall_starts = metrics.rising_edges(fallen(rec, cfg.fall_height, height))
    ev = _events(rec, cfg, fall_starts, env_cfg.dt)
    for i in metrics.rising_edges(rec.array("damping").astype(bool)):
        marks.append((float(t[i]), "estop", ""))
    resume = _resume_time(rec, plan, cfg, env_cfg.dt)
    landed, stood_up = _landing(rec, cfg, fall_starts, env_cfg.dt)
    swings = _swings(rec, fail, env_cfg.termination.sink_min_ref_height)
    series = None
    if keep:
        series = {k: np.round(rec.array(k), 4).tolist() for k in ("t", "mpbpe", "g_mpbpe")}
    return TrialResult(
        policy=policy,
        mode=mode,
        plan=plan,
        success=(all(reached) and fail is None) if plan.targets else resume is not None,
        failed_at=None if fail is None else float(t[fail]),
        reached=tuple(reached),
        time_to_reach=tuple(ttr),
        sums=sums,
        resume_time=resume,
        landed=landed,
        stood_up=stood_up,
        duration=float(t[-1]) if len(t) else 0.0,
        marks=sorted(marks),
        series=series,
        paths=rec.paths,
        estop_entries=rec.estop_entries,
        swings=swings,
        **ev,
    )


def _swings(rec: Recorder, fail: int | None, raised: float) -> dict[str, tuple[int, int]]:
    """Per reference skill, ``metrics.swing_air`` over the trial's counted frames.

    Counted: imitation frames up to the failure, under a raised reference, not damped (an
    e-stop holds the reference, often mid-swing, while the robot goes limp).
    """
    if not rec.rows["t"]:
        return {}
    mask = rec.array("imitating").astype(bool) & ~rec.array("damping").astype(bool)
    mask &= rec.array("ref_root_pos_w")[:, 2] > raised
    if fail is not None:
        mask[fail + 1 :] = False
    skill = rec.array("skill")
    ref_air, robot_air = rec.array("ref_foot_air"), rec.array("robot_foot_air")
    out = {}
    for name in dict.fromkeys(skill.tolist()):
        air, n = metrics.swing_air(ref_air, robot_air, mask & (skill == name))
        if n:
            out[name] = (air, n)
    return out


# --- workers ------------------------------------------------------------------------------------
NO_RECOVERY_B = 1e9
"""B for the 'none' mode: never e-stop (with drift replans off, the reference keeps playing)."""


@dataclass(frozen=True)
class PolicySpec:
    """What a worker needs to build a Runtime: a checkpoint (or none) and the motions."""

    label: str
    """Row name in the table."""
    checkpoint: str | None
    """Path to checkpoint.pt; None = zero residual (reference joints + balance prior, PD)."""
    motions: str = "builtin"
    """Library name or folder (``load_library``)."""


@dataclass(frozen=True)
class TrialTask:
    """One unit of work for a worker."""

    spec: PolicySpec
    plan: TrialPlan
    cfg: TrialCfg
    mode: str = "scheduler"
    """``scheduler``: full online scheduler; ``none``: no e-stop or drift replanning."""
    keep_series: bool = False
    graph: GraphCfg = field(default_factory=GraphCfg)
    """Skill graph the scheduler plans over (``switch eval --graph.*``)."""
    scheduler: SchedulerCfg = field(default_factory=SchedulerCfg)
    """Scheduler settings (``switch eval --scheduler.*``); mode ``none`` turns its recovery off."""


DEFAULT_GRAPH = GraphCfg()
"""The skill graph trials plan over unless ``--graph.*`` says otherwise (frozen, shared)."""
DEFAULT_SCHEDULER = SchedulerCfg()
"""The scheduler settings trials run with unless ``--scheduler.*`` says otherwise."""
_RUNTIMES: dict[tuple, object] = {}
"""Per-process cache: (checkpoint, motions, mode, graph, scheduler config) -> Runtime."""


def runtime_cfg(
    mode: str, graph: GraphCfg = DEFAULT_GRAPH, scheduler: SchedulerCfg = DEFAULT_SCHEDULER
):
    """RuntimeCfg of a recovery mode (``scheduler`` as given, or its recovery disabled)."""
    from switch_app.eval.runtime import RuntimeCfg

    if mode == "scheduler":
        return RuntimeCfg(scheduler=scheduler, graph=graph)
    if mode == "none":
        off = replace(scheduler, B=NO_RECOVERY_B, drift_replan=False)
        return RuntimeCfg(scheduler=off, graph=graph)
    raise ValueError(f"unknown recovery mode {mode!r}; use scheduler or none")


def get_runtime(
    spec: PolicySpec,
    mode: str,
    graph: GraphCfg = DEFAULT_GRAPH,
    scheduler: SchedulerCfg = DEFAULT_SCHEDULER,
):
    """Return this process's Runtime for (spec, mode, graph, scheduler), built on first use."""
    key = (spec.checkpoint, spec.motions, mode, graph, scheduler)
    if key not in _RUNTIMES:
        from switch_app.eval.runtime import Runtime
        from switch_app.motion.manifest import load_library

        library = load_library(spec.motions)
        cfg = runtime_cfg(mode, graph, scheduler)
        if spec.checkpoint is None:
            _RUNTIMES[key] = Runtime(library, None, cfg)
        else:
            _RUNTIMES[key] = Runtime.from_checkpoint(Path(spec.checkpoint), library, cfg)
    return _RUNTIMES[key]


def run_task(task: TrialTask) -> TrialResult:
    """Run one task in this process."""
    rt = get_runtime(task.spec, task.mode, task.graph, task.scheduler)
    if task.plan.targets:
        return run_level_trial(rt, task.plan, task.cfg, task.spec.label, task.keep_series)
    return run_recovery_trial(rt, task.plan, task.cfg, task.spec.label, task.mode, task.keep_series)


def _init_worker() -> None:
    """Pin each worker to one thread (the machine is shared; parallelism is across trials)."""
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)


def run_tasks(tasks: Sequence[TrialTask], workers: int = 2, progress=None) -> list[TrialResult]:
    """Run tasks on ``workers`` processes (1: in this process); results in task order.

    Results do not depend on ``workers``: a trial is a pure function of its plan, because
    ``Runtime.start_at`` resets robot, reference, scheduler and clock.
    """
    if workers <= 1 or len(tasks) <= 1:
        out = []
        for t in tasks:
            out.append(run_task(t))
            if progress:
                progress(out[-1])
        return out
    import multiprocessing as mp

    env = os.environ.get("OMP_NUM_THREADS")
    os.environ["OMP_NUM_THREADS"] = "1"  # spawned workers read it before importing numpy
    try:
        ctx = mp.get_context("spawn")
        with ctx.Pool(min(workers, len(tasks)), initializer=_init_worker) as pool:
            out = []
            for r in pool.imap(run_task, tasks, chunksize=1):
                out.append(r)
                if progress:
                    progress(r)
            return out
    finally:
        if env is None:
            os.environ.pop("OMP_NUM_THREADS", None)
        else:
            os.environ["OMP_NUM_THREADS"] = env


def with_series(tasks: list[TrialTask], per_level: int) -> list[TrialTask]:
    """Mark the first ``per_level`` trials of each (policy, mode, level) to keep series."""
    return [replace(t, keep_series=t.plan.index < per_level) for t in tasks]
