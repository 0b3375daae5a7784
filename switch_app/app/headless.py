"""Headless mode: run a timed command script as fast as possible, report outcomes (layer: app).

A script is ``"T:TOKEN,T:TOKEN,..."`` with T in sim seconds and TOKEN one of: a skill name
(switch to it), ``push_front|push_back|push_left|push_right`` (optionally ``@NEWTONS``),
``estop``, ``release`` (of a user e-stop), ``reset``, ``planner_graph`` or ``planner_nn``.
Each command's outcome is judged in its window, from its time to the next command's (or the
end): did the scheduler install a path, did the reference reach the commanded skill in
tracking mode (and when), falls, e-stops, recoveries.
A fall is |root z - reference root z| above ``fall_height`` (the env's failure check).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from switch_app.app.session import PUSH_DIRECTIONS, Session, event_kind
from switch_app.eval.runtime import EStop, Release, Reset, SetPlanner, SwitchSkill


@dataclass(frozen=True)
class ScriptItem:
    """One timed command of a script."""

    t: float
    """Sim time at which the command is submitted, s."""
    token: str
    """The command token as written (see the module docstring)."""


@dataclass(frozen=True)
class HeadlessCfg:
    """Headless run settings."""

    duration: float = 10.0
    """Sim seconds to run."""
    push_magnitude: float = 500.0
    """Force of a push token without ``@N``, N."""
    push_duration: float = 0.2
    """Duration of a push, s."""
    fall_height: float = 0.3
    """|root z - reference root z| that counts as a fall, m."""


def parse_script(text: str, skills: tuple[str, ...]) -> list[ScriptItem]:
    """Parse ``"0:kick,3:push_front,6:dance"`` into items sorted by time (ValueError if bad)."""
    items = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        t, sep, token = part.partition(":")
        try:
            when = float(t)
        except ValueError:
            when = float("nan")
        if not sep or not np.isfinite(when) or when < 0:
            raise ValueError(f"script item '{part}': expected TIME:COMMAND with TIME >= 0 in s")
        token = token.strip()
        _check_token(token, skills)
        items.append(ScriptItem(when, token))
    return sorted(items, key=lambda i: i.t)


_OTHER_TOKENS = ("estop", "release", "reset", "planner_graph", "planner_nn")
"""Tokens that are not skills (pushes aside)."""


def check_reachable(script: list[ScriptItem], commandable: tuple[str, ...]) -> None:
    """Raise ValueError for a command to a skill no path reaches from the initial skill.

    The scheduler would replan such a command for the whole run (roll_over, which starts face
    down, on builtin-roll).
    """
    for item in script:
        if item.token in _OTHER_TOKENS or item.token.startswith("push_"):
            continue
        if item.token not in commandable:
            raise ValueError(
                f"script command '{item.token}' at {item.t:g} s: no path from the initial skill "
                f"reaches '{item.token}', a recovery enters it (commandable: "
                f"{', '.join(commandable)})"
            )


def _check_token(token: str, skills: tuple[str, ...]) -> None:
    ok = token in skills or token in _OTHER_TOKENS
    if token.startswith("push_"):
        side, _, force = token[5:].partition("@")
        ok = side in PUSH_DIRECTIONS and (not force or force.replace(".", "", 1).isdigit())
    if not ok:
        pushes = ", ".join(f"push_{d}" for d in PUSH_DIRECTIONS)
        raise ValueError(
            f"script command '{token}': expected a skill ({', '.join(skills)}), {pushes} "
            "(optionally @NEWTONS), estop, release, reset, planner_graph or planner_nn"
        )


def submit_token(session: Session, token: str, cfg: HeadlessCfg) -> object:
    """Submit the command a token stands for; return the command."""
    if token.startswith("push_"):
        side, _, force = token[5:].partition("@")
        return session.push(side, float(force) if force else cfg.push_magnitude, cfg.push_duration)
    simple = {"estop": EStop(), "release": Release(), "reset": Reset()}
    simple.update(planner_graph=SetPlanner("graph"), planner_nn=SetPlanner("nn"))
    cmd = simple.get(token) or SwitchSkill(token)
    session.submit(cmd)
    return cmd


class _Recorder:
    """Per-tick trace of a headless run (compact arrays, events with their times)."""

    def __init__(self, skills: tuple[str, ...], fall_height: float, t0: float):
        self.skills, self.fall_height, self.t0 = skills, fall_height, t0
        self.t: list[float] = []
        self.skill: list[int] = []
        self.tracking: list[bool] = []
        self.fallen: list[bool] = []
        self.errors: list[tuple[float, float, float]] = []
        self.events: list[tuple[float, str, dict]] = []

    def __call__(self, snap: dict) -> None:
        t = float(snap["t"]) - self.t0  # script time: the runtime's clock may not start at 0
        self.t.append(t)
        self.skill.append(self.skills.index(snap["ref_skill"]))
        self.tracking.append((snap.get("scheduler") or {}).get("mode") == "tracking")
        self.fallen.append(bool(abs(snap["qpos"][2] - snap["ref_qpos"][2]) > self.fall_height))
        e = snap.get("errors") or {}
        self.errors.append(tuple(float(e.get(k, np.nan)) for k in ("mpbpe", "g_mpbpe", "mpjpe")))
        for ev in snap.get("events") or ():
            te = float(ev["t"]) - self.t0 if "t" in ev else t
            self.events.append((te, event_kind(ev).lower(), ev))

    def window(self, t0: float, t1: float) -> dict:
        """Summarise ticks and events in [t0, t1)."""
        t, fallen = np.asarray(self.t), np.asarray(self.fallen, bool)
        onsets = t[fallen & ~np.concatenate([[False], fallen[:-1]])]  # a fall starts
        kinds = [k for (te, k, _) in self.events if t0 <= te < t1]
        fallen = fallen[(t >= t0) & (t < t1)]
        return {
            "falls": int(np.count_nonzero((onsets >= t0) & (onsets < t1))),
            "estops": sum(_is_estop(k) for k in kinds),
            "recoveries": sum(k == "recovered" for k in kinds),
            "path_installed": "path_installed" in kinds,
            "events": kinds,
            "fallen_at_end": bool(fallen[-1]) if len(fallen) else False,
        }

    def first_reach(self, skill: str, t0: float, t1: float) -> float | None:
        """First time in [t0, t1) the reference is on ``skill`` in tracking mode, else None."""
        k = self.skills.index(skill)
        for t, s, ok in zip(self.t, self.skill, self.tracking, strict=True):
            if t0 <= t < t1 and s == k and ok:
                return t
        return None


def _is_estop(kind: str) -> bool:
    return kind in ("estop", "e_stop", "emergency_stop")


def _outcome(rec: _Recorder, item: ScriptItem, cmd: object, t1: float) -> dict:
    out = {"t": item.t, "command": item.token, **rec.window(item.t, t1)}
    if isinstance(cmd, SwitchSkill):
        reached = rec.first_reach(cmd.skill, item.t, t1)
        out.update(kind="skill", reached=reached is not None)
        out["reach_time_s"] = None if reached is None else round(reached - item.t, 3)
    elif type(cmd).__name__ == "Push":
        out.update(kind="push", force=list(cmd.force), fell=out["falls"] > 0)  # type: ignore[attr-defined]
        out["recovered"] = out["fell"] and not out["fallen_at_end"]
    else:
        out["kind"] = type(cmd).__name__.lower()
    return out


def run_headless(session: Session, script: list[ScriptItem], cfg: HeadlessCfg) -> dict:
    """Tick ``cfg.duration`` sim seconds, submitting ``script`` on time; return the report."""
    rec = _Recorder(session.skill_names, cfg.fall_height, float(session.snapshot()["t"]))
    session.hooks.append(rec)
    pending, sent = list(script), []
    n_ticks = int(round(cfg.duration / session.dt))
    wall0 = time.perf_counter()
    try:
        for i in range(n_ticks):
            t = i * session.dt
            while pending and pending[0].t <= t + 1e-9:
                item = pending.pop(0)
                sent.append((item, submit_token(session, item.token, cfg)))
            session.tick()
    finally:
        session.hooks.remove(rec)
    wall = time.perf_counter() - wall0
    ends = [it.t for it, _ in sent[1:]] + [float("inf")]
    outcomes = [_outcome(rec, it, cmd, t1) for (it, cmd), t1 in zip(sent, ends, strict=True)]
    return _report(rec, outcomes, wall, n_ticks * session.dt, session)


def _report(rec: _Recorder, outcomes: list[dict], wall: float, sim_s: float, session) -> dict:
    whole = rec.window(-1.0, float("inf"))
    errs = np.asarray(rec.errors) if rec.errors else np.full((1, 3), np.nan)
    snap = session.snapshot()
    return {
        "sim_s": round(sim_s, 3),
        "wall_s": round(wall, 3),
        "real_time_factor": round(sim_s / wall, 3) if wall > 0 else None,
        "ticks": len(rec.t),
        "tick_ms_mean": round(wall / max(len(rec.t), 1) * 1e3, 3),
        "falls": whole["falls"],
        "estops": whole["estops"],
        "recoveries": whole["recoveries"],
        "mean_errors": dict(zip(("mpbpe", "g_mpbpe", "mpjpe"), _mean(errs), strict=True)),
        "commands": outcomes,
        "final": {"skill": snap.get("ref_skill"), "mode": _mode(snap)},
    }


def _mode(snap: dict) -> str | None:
    return (snap.get("scheduler") or {}).get("mode")


def _mean(errs: np.ndarray) -> list[float | None]:
    with np.errstate(all="ignore"):
        m = np.nanmean(errs, axis=0)
    return [None if not np.isfinite(v) else round(float(v), 5) for v in m]
