"""Runtime: the 50 Hz loop owning one MuJoCo G1, the policy and the scheduler (layer: eval).

Each ``tick``: apply queued commands at the tick boundary -> the scheduler observes the robot
state -> the policy maps the observation (same layout as training, from the checkpoint) to
an action, or the damping controller takes over during an e-stop -> PD targets -> physics.
Commands arrive from any thread through a queue; ``snapshot()`` gives a consistent copy of
robot state, reference, scheduler state, planned path and tracking errors for UIs and logs.
The env is the training env with one instance and no auto-reset, so observations match.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from switch_app.graph import StateFeaturizer, commandable_skills, load_or_build
from switch_app.graph.config import GraphCfg
from switch_app.motion.library import MotionLibrary
from switch_app.policy.policy import SCHEDULER_KEY, Policy, PolicyError, onnx_metadata
from switch_app.reference.frame import FrameTable
from switch_app.scheduler import OnlineScheduler, SchedulerCfg
from switch_app.scheduler.intents import EStop, Release, RequestSkill, SetPlanner
from switch_app.sim.env import EnvCfg, TrackingEnv
from switch_app.sim.observations import ObsCfg
from switch_app.sim.prior import BalancePriorCfg

# --- commands (plain data; UIs put them on the queue) ----------------------------------------
# Scheduler intents (RequestSkill, EStop, Release, SetPlanner) pass through to the scheduler;
# ``SwitchSkill`` is the UI-facing name of RequestSkill. Push and Reset act on the simulation.
SwitchSkill = RequestSkill


@dataclass(frozen=True)
class Push:
    """Apply an external force to the torso for a while (world frame, N)."""

    force: tuple[float, float, float]
    duration: float = 0.2


@dataclass(frozen=True)
class Reset:
    """Put the robot back on the initial skill's first frame."""


Command = RequestSkill | EStop | Release | SetPlanner | Push | Reset


@dataclass(frozen=True)
class RuntimeCfg:
    """Deployment settings."""

    scheduler: SchedulerCfg = field(default_factory=SchedulerCfg)
    """Thresholds and planner of the online scheduler."""
    graph: GraphCfg = field(default_factory=GraphCfg)
    """Skill graph the scheduler plans over: edges, buffers and hop costs (the policy was
    trained on the default's edges; the hop costs are deployment-only)."""
    push_body: str = "torso_link"
    """Body that pushes act on."""
    damping_scale: float = 1.0
    """E-stop damping: PD targets follow the measured joints, so only Kd acts (times this)."""
    use_onnx: bool = False
    """Run the policy with ONNX Runtime (exported next to the checkpoint) instead of torch."""


def policy_scheduler(cfg: SchedulerCfg, policy: Policy) -> tuple[SchedulerCfg, dict]:
    """Return ``cfg`` with the policy's scheduler settings, and the settings it took.

    A setting applies where ``cfg`` has ``SchedulerCfg``'s default for the field, so a flag
    the user passed wins (one set to the default value itself does not: the policy's stands).
    A field ``SchedulerCfg`` lacks, or a value it refuses, raises PolicyError naming the file.
    """
    wanted = policy.metadata.get(SCHEDULER_KEY) or {}
    where = f"{policy.source}: metadata '{SCHEDULER_KEY}'"
    if not isinstance(wanted, dict):
        raise PolicyError(f"{where}: expected a mapping of SchedulerCfg fields, got {wanted!r}")
    default = SchedulerCfg()
    known = {f.name for f in fields(SchedulerCfg)}
    taken = {}
    for key, value in wanted.items():
        if key not in known:
            raise PolicyError(f"{where}: SchedulerCfg has no field '{key}'")
        if isinstance(value, dict):  # planner_cfg: its own fields are not settable here
            raise PolicyError(f"{where}: '{key}' takes a value or a list, got {value!r}")
        if getattr(cfg, key) == getattr(default, key):
            taken[key] = tuple(value) if isinstance(value, list) else value
    try:
        return replace(cfg, **taken), taken
    except (TypeError, ValueError) as e:
        raise PolicyError(f"{where}: {e}") from None


def env_cfg_from_checkpoint(config: dict | None) -> EnvCfg:
    """Rebuild the single-env EnvCfg a policy was trained with (obs layout, action, prior)."""
    if not config:
        return EnvCfg(num_envs=1, auto_reset=False)
    env = config["env"]
    return EnvCfg(
        num_envs=1,
        timestep=float(env["timestep"]),
        decimation=int(env["decimation"]),
        action_mode=str(env["action_mode"]),
        obs=ObsCfg(**env["obs"]),
        balance_prior=BalancePriorCfg(**env["balance_prior"]),
        auto_reset=False,
    )


class Runtime:
    """One simulated G1 driven by a policy and the online scheduler."""

    def __init__(
        self,
        library: MotionLibrary,
        policy: Policy | None = None,
        cfg: RuntimeCfg = RuntimeCfg(),
        config: dict | None = None,
    ):
        self.cfg, self.library, self.policy = cfg, library, policy
        self._check_skills()  # before the scheduler: a policy's settings may name its skills
        self.policy_settings: dict = {}
        """Scheduler settings ``from_checkpoint`` took from the policy (``policy_scheduler``)."""
        self.graph, _, _ = load_or_build(library, cfg.graph)
        self.table = FrameTable(library)
        env_cfg = env_cfg_from_checkpoint(config)
        self.scheduler = OnlineScheduler(
            self.graph, self.table, StateFeaturizer(_fk_model(), self.graph.cfg), cfg.scheduler
        )
        self.env = TrackingEnv(env_cfg, self.scheduler)
        self._check_policy()
        self._commands: queue.Queue[Command] = queue.Queue()
        self._lock = threading.Lock()
        self._push_left = 0
        self._push_force = np.zeros(3)
        self._push_body = self.env.model.body(cfg.push_body).id
        self.t = 0.0
        self.tick_count = 0
        self.last_errors: dict[str, float] = {}
        self.last_reward = 0.0
        """Weighted reward of the last step, before dt and without the termination term."""
        self.timing = {"policy_ms": 0.0, "tick_ms": 0.0}
        self._obs = self.env.reset_all()
        self._snapshot = self._make_snapshot({})

    @classmethod
    def from_checkpoint(cls, path: Path, library: MotionLibrary, cfg: RuntimeCfg = RuntimeCfg()):
        """Load a shipped policy checkpoint (and its training config) into a runtime."""
        policy = Policy.load(path)
        if cfg.use_onnx:
            policy.use_onnx(_fresh_onnx(policy, Path(path).with_name("policy.onnx")))
        scheduler, taken = policy_scheduler(cfg.scheduler, policy)
        runtime = cls(library, policy, replace(cfg, scheduler=scheduler), policy.config)
        runtime.policy_settings = taken
        return runtime

    def _check_policy(self) -> None:
        if self.policy is None:
            return
        want = self.policy.metadata.get("obs_layout")
        have = self.env.obs_layout()
        if want is not None and _plain(want) != _plain(have):
            raise PolicyError(
                f"{self.policy.source}: observation layout {want} does not match the env {have}"
            )

    def _check_skills(self) -> None:
        names = None if self.policy is None else self.policy.metadata.get("skill_names")
        if names is not None and tuple(names) != self.library.skill_names:
            raise PolicyError(
                f"{self.policy.source}: trained on skills {names}, library has "
                f"{self.library.skill_names}"
            )

    def library_note(self) -> str | None:
        """Say so when the library's frames are not the ones the policy was trained on.

        Not an error: the skills match (``_check_skills``), and a clip recorded in MuJoCo
        (``roll_over``) differs in its last bits between machines, which changes the hash.
        An edited library changes it too; the policy may then track it worse.
        """
        trained = None if self.policy is None else self.policy.metadata.get("library_hash")
        have = self.library.content_hash()
        if not trained or trained == have:
            return None
        return (
            f"library '{self.library.name}' here has sha256 {have[:8]}, {self.policy.source} "
            f"was trained on {trained[:8]}: an edited library, or frames recorded in MuJoCo "
            "on another machine (roll_over), which differ in the last bits"
        )

    # --- commands ------------------------------------------------------------------------
    def submit(self, command: Command) -> None:
        """Queue a command; it is applied at the next tick boundary (thread-safe).

        A bad skill or planner name raises here, in the caller's thread, never in the loop.
        """
        if isinstance(command, RequestSkill) and command.skill not in self.library.skill_names:
            raise ValueError(f"unknown skill '{command.skill}' (have {self.library.skill_names})")
        if isinstance(command, SetPlanner) and command.name not in ("graph", "nn"):
            raise ValueError(f"unknown planner '{command.name}' (expected 'graph' or 'nn')")
        self._commands.put(command)

    def _apply_commands(self) -> list[str]:
        applied = []
        while True:
            try:
                c = self._commands.get_nowait()
            except queue.Empty:
                return applied
            applied.append(type(c).__name__)
            if isinstance(c, RequestSkill | EStop | Release | SetPlanner):
                self.scheduler.push(c)
            elif isinstance(c, Push):
                self._push_force = np.asarray(c.force, dtype=np.float64)
                self._push_left = max(1, int(round(c.duration / self.env.cfg.dt)))
            elif isinstance(c, Reset):
                self._obs = self.env.reset_all()
                self._push_left = 0

    def start_at(self, skill: str, frame: int = 0) -> dict:
        """Restart on ``skill``'s frame ``frame``: robot on the reference, clock at 0 (eval hook).

        Queued commands and pushes are dropped; ``skill`` becomes the commanded skill.
        """
        while not self._commands.empty():
            self._commands.get_nowait()
        self.scheduler.start_at(skill, frame)
        self._obs = self.env.reset_all()
        self.scheduler.drain_events()
        self._push_left, self.t, self.tick_count = 0, 0.0, 0
        self.last_errors, self.last_reward = {}, 0.0
        snap = self._make_snapshot({})
        with self._lock:
            self._snapshot = snap
        return snap

    # --- loop ----------------------------------------------------------------------------
    def tick(self) -> dict:
        """Run one control step and return the new snapshot."""
        t0 = time.perf_counter()
        applied = self._apply_commands()
        robot = self.env.robot_state()
        self.scheduler.observe(robot.qpos[0].copy(), robot.qvel[0].copy(), self.t)
        self.env.xfrc[:] = 0.0
        if self._push_left > 0:
            self.env.xfrc[0, self._push_body, :3] = self._push_force
            self._push_left -= 1
        t1 = time.perf_counter()
        action = self.policy.act(self._obs) if self.policy is not None else np.zeros((1, 29))
        self.timing["policy_ms"] = (time.perf_counter() - t1) * 1e3
        targets = None
        if self.scheduler.damping:
            targets = robot.joint_pos.copy()  # kp * 0: only the Kd term acts
            action = np.zeros((1, 29))
        self._obs, _, _, extras = self.env.step(action, targets)
        self.t += self.env.cfg.dt
        self.tick_count += 1
        self.last_errors = {k: float(v[0]) for k, v in extras["errors"].items()}
        self.last_reward = float(sum(v[0] for v in extras["terms"].values()))
        self.timing["tick_ms"] = (time.perf_counter() - t0) * 1e3
        snap = self._make_snapshot({"commands": applied})
        with self._lock:
            self._snapshot = snap
        return snap

    def _make_snapshot(self, extra: dict) -> dict:
        robot, ref = self.env.robot_state(), self.env.source.current()
        return {
            "t": self.t,
            "tick": self.tick_count,
            "qpos": robot.qpos[0].copy(),
            "qvel": robot.qvel[0].copy(),
            "ref_qpos": np.concatenate([ref.root_pos_w[0], ref.root_quat_w[0], ref.joint_pos[0]]),
            "ref_skill": self.library.skill_names[int(ref.skill[0])],
            "ref_frame": int(ref.frame[0]),
            "kappa": int(ref.kappa[0]),
            "errors": dict(self.last_errors),
            "push": self._push_force.copy() if self._push_left > 0 else None,
            "scheduler": self.scheduler.snapshot(),
            "events": self.scheduler.drain_events(),
            "timing": dict(self.timing),
            **extra,
        }

    def snapshot(self) -> dict:
        """Return the latest snapshot (thread-safe)."""
        with self._lock:
            return self._snapshot

    def run(self, stop: threading.Event, speed: float = 1.0, paused: threading.Event | None = None):
        """Tick in real time (times ``speed``) until ``stop`` is set."""
        next_t = time.perf_counter()
        while not stop.is_set():
            if paused is not None and paused.is_set():
                time.sleep(0.01)
                next_t = time.perf_counter()
                continue
            self.tick()
            next_t += self.env.cfg.dt / max(speed, 1e-3)
            time.sleep(max(0.0, next_t - time.perf_counter()))

    def commandable_skills(self) -> tuple[str, ...]:
        """Skills a command can reach from the initial skill (the rest: recoveries only)."""
        cfg = self.scheduler.cfg
        return commandable_skills(self.graph, cfg.tau, cfg.initial_skill)

    def close(self) -> None:
        """Release the physics thread pool."""
        self.env.close()


def _fresh_onnx(policy: Policy, onnx: Path) -> Path:
    """Return an ONNX export of ``policy``; re-export when the file is missing or stale.

    Stale = its metadata names another iteration or step count than the checkpoint (a
    training run refreshed checkpoint.pt after the export).
    """
    if onnx.exists():
        try:
            meta = onnx_metadata(onnx)
        except Exception:  # noqa: BLE001 - unreadable file: export anew
            meta = {}
        keys = ("iteration", "env_steps")
        if all(meta.get(k) == policy.metadata.get(k) for k in keys):
            return onnx
    return policy.export_onnx(onnx)


def _fk_model():
    from switch_app.robot import g1

    return g1.load_model(copy=False)


def _plain(x):
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x
