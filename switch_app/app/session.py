"""Session: the one thread that owns and ticks the Runtime; others enqueue intents (layer: app).

UI callbacks (viser runs them on a thread pool, any number of browser tabs at once) only call
``submit``/``push``/``pause``/``step``/``set_speed``, which put plain data on the Runtime's
queue or flip thread-safe flags. The session thread ticks in real time (times ``speed``),
keeps a short history of errors and similarity for the plots, collects scheduler events
(each snapshot carries only its own tick's events) and runs tick hooks such as the rerun
logger. A failing tick or hook is reported and pauses the session; it never kills the server.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from switch_app.eval.runtime import Command, Push
from switch_app.reference.frame import yaw_of

HISTORY_FIELDS = ("t", "mpbpe", "g_mpbpe", "mpjpe", "sim", "A", "B")
"""Columns of ``Session.history()``."""
PUSH_DIRECTIONS = ("front", "back", "left", "right")
"""Sides a push can come from (seen from the robot)."""


class RuntimeLike(Protocol):
    """What the app needs from ``switch_app.eval.runtime.Runtime``."""

    library: object
    graph: object
    env: object

    def submit(self, command: Command) -> None: ...
    def tick(self) -> dict: ...
    def snapshot(self) -> dict: ...
    def commandable_skills(self) -> tuple[str, ...]: ...
    def close(self) -> None: ...


@dataclass(frozen=True)
class SessionCfg:
    """Session loop settings."""

    speed: float = 1.0
    """Simulation speed, times real time."""
    history_s: float = 10.0
    """Seconds of errors and similarity kept for the live plots."""
    max_events: int = 200
    """Scheduler events kept for the event list."""
    max_speed: float = 8.0
    """Upper bound of ``set_speed``."""


def heading_yaw(quat_wxyz: np.ndarray) -> float:
    """Return the yaw (rad) of a wxyz quaternion: the heading of the robot's x axis."""
    return float(yaw_of(np.asarray(quat_wxyz, dtype=np.float64)))


def push_force(direction: str, magnitude: float, yaw: float) -> tuple[float, float, float]:
    """Return the world-frame force (N) of a push from ``direction`` of a robot heading ``yaw``.

    A push *from the front* acts along -heading, from the back along +heading, from the left
    along the robot's right (-left axis), from the right along +left axis.
    """
    heading = np.array([np.cos(yaw), np.sin(yaw)])
    left = np.array([-np.sin(yaw), np.cos(yaw)])
    sides = {"front": -heading, "back": heading, "left": -left, "right": left}
    if direction not in sides:
        raise ValueError(f"push direction must be one of {PUSH_DIRECTIONS}, got '{direction}'")
    fx, fy = magnitude * sides[direction]
    return (float(fx), float(fy), 0.0)


def history_row(snap: dict) -> np.ndarray:
    """Return one (7,) history row (see ``HISTORY_FIELDS``) from a snapshot; NaN when missing."""
    err, sched = snap.get("errors") or {}, snap.get("scheduler") or {}
    vals = [snap.get("t"), err.get("mpbpe"), err.get("g_mpbpe"), err.get("mpjpe")]
    vals += [sched.get("sim"), sched.get("A"), sched.get("B")]
    return np.array([np.nan if v is None else float(v) for v in vals])


def event_kind(event: dict) -> str:
    """Return the name of a scheduler event dict (its ``kind``/``type``/``event`` entry)."""
    return str(event.get("kind") or event.get("type") or event.get("event") or "event")


def event_text(event: dict) -> str:
    """One line for a scheduler event dict: ``t  kind  details``."""
    kind = event_kind(event)
    rest = {k: v for k, v in event.items() if k not in ("kind", "type", "event", "t")}
    details = " ".join(f"{k}={_short(v)}" for k, v in rest.items())
    t = event.get("t")
    return f"{t:7.2f}s {kind} {details}".rstrip() if t is not None else f"{kind} {details}".rstrip()


def _short(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    text = str(v)
    return text if len(text) <= 40 else text[:37] + "..."


class Session:
    """Own a Runtime and the thread that ticks it."""

    def __init__(self, runtime: RuntimeLike, cfg: SessionCfg = SessionCfg()):
        self.runtime, self.cfg = runtime, cfg
        self.dt = float(runtime.env.cfg.dt)
        self.skill_names: tuple[str, ...] = tuple(runtime.library.skill_names)
        self.commandable: tuple[str, ...] = tuple(runtime.commandable_skills())
        """Skills with a path from the initial skill; the others are entered by recoveries."""
        self.hooks: list[Callable[[dict], None]] = []
        self.error: str | None = None
        self._speed = cfg.speed
        self._paused = threading.Event()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._steps = 0
        self._thread: threading.Thread | None = None
        n = max(2, int(round(cfg.history_s / self.dt)))
        self._hist = np.full((n, len(HISTORY_FIELDS)), np.nan)
        self._hist_len = 0
        self._events: deque[dict] = deque(maxlen=cfg.max_events)
        self.ticks = 0
        self.tick_ms = 0.0

    # --- intents (any thread) -----------------------------------------------------------
    def submit(self, command: Command) -> None:
        """Queue a Runtime command (thread-safe; applied at the next tick)."""
        self.runtime.submit(command)

    def push(self, direction: str, magnitude: float, duration: float) -> Push:
        """Queue a push from ``direction`` relative to the robot's current heading."""
        yaw = heading_yaw(self.snapshot()["qpos"][3:7])
        cmd = Push(force=push_force(direction, magnitude, yaw), duration=float(duration))
        self.submit(cmd)
        return cmd

    def set_speed(self, speed: float) -> float:
        """Set the simulation speed (clamped to (0, max_speed]); return it."""
        self._speed = float(np.clip(speed, 0.05, self.cfg.max_speed))
        return self._speed

    @property
    def speed(self) -> float:
        """Simulation speed, times real time."""
        return self._speed

    def pause(self, paused: bool = True) -> None:
        """Pause or resume ticking."""
        (self._paused.set if paused else self._paused.clear)()

    @property
    def paused(self) -> bool:
        """Whether ticking is paused."""
        return self._paused.is_set()

    def step(self, n: int = 1) -> None:
        """Run ``n`` ticks while paused (ignored while running)."""
        with self._lock:
            self._steps += max(0, int(n))

    # --- reads (any thread) -------------------------------------------------------------
    def snapshot(self) -> dict:
        """Return the Runtime's latest snapshot."""
        return self.runtime.snapshot()

    def history(self) -> np.ndarray:
        """Return a copy of the plot history (n, 7), oldest first (see ``HISTORY_FIELDS``)."""
        with self._lock:
            return self._hist[-self._hist_len :].copy() if self._hist_len else self._hist[:0]

    def events(self) -> list[dict]:
        """Return the recent scheduler events, oldest first."""
        with self._lock:
            return list(self._events)

    # --- the session thread -------------------------------------------------------------
    def tick(self) -> dict:
        """Tick the Runtime once and do the bookkeeping (session thread or headless only)."""
        t0 = time.perf_counter()
        snap = self.runtime.tick()
        row = history_row(snap)
        with self._lock:
            self._hist = np.roll(self._hist, -1, axis=0)
            self._hist[-1] = row
            self._hist_len = min(self._hist_len + 1, len(self._hist))
            self._events.extend(snap.get("events") or ())
        for hook in list(self.hooks):
            try:
                hook(snap)
            except Exception:  # noqa: BLE001 - a broken logger must not stop the robot
                self.hooks.remove(hook)
                print(f"switch-app: tick hook {hook!r} failed, removed:\n{traceback.format_exc()}")
        self.ticks += 1
        self.tick_ms = (time.perf_counter() - t0) * 1e3
        return snap

    def start(self) -> None:
        """Start the session thread (ticks in real time until ``stop``)."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="switch-session", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the session thread and wait for it."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def close(self) -> None:
        """Stop ticking and release the Runtime."""
        self.stop()
        self.runtime.close()

    def _take_step(self) -> bool:
        with self._lock:
            if self._steps > 0:
                self._steps -= 1
                return True
            return False

    def _run(self) -> None:
        next_t = time.perf_counter()
        while not self._stop.is_set():
            if self.paused and not self._take_step():
                time.sleep(0.01)
                next_t = time.perf_counter()
                continue
            try:
                self.tick()
            except Exception:  # noqa: BLE001 - report and pause; the server stays up
                self.error = traceback.format_exc()
                print(f"switch-app: tick failed, session paused:\n{self.error}", flush=True)
                self.pause()
                continue
            next_t += self.dt / self._speed
            lag = next_t - time.perf_counter()
            if lag < -0.25:  # far behind (slow machine): drop the debt instead of bursting
                next_t = time.perf_counter()
            time.sleep(max(0.0, lag))
