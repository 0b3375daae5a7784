"""Rerun logging of Runtime snapshots, once per tick, to an .rrd file or a viewer (layer: app).

Entity layout (timelines ``sim_time`` (duration, s) and ``tick`` (sequence)):

- ``errors``      Scalars (3,): E_mpbpe (m), E_g-mpbpe (m), E_mpjpe (rad)
- ``similarity``  Scalars (3,): sim, A, B of the scheduler (when it reports them)
- ``push``        Scalars (3,): world-frame force on the torso (N), zero when no push acts
- ``timing``      Scalars (2,): tick_ms, policy_ms
- ``events``      TextLog: each scheduler event (switch requested, path installed, e-stop,
                  recovered, ...); e-stops at WARN level
- ``commands``    TextLog: each command the Runtime applied this tick (SwitchSkill, Push, ...)
- ``scheduler/mode`` TextLog: the scheduler mode, logged when it changes

One vector-valued entity per group: rerun's per-entity cost dominates (one 3-vector costs
about the same as one scalar), so this keeps logging near 0.05 ms per tick.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from switch_app.app.session import event_kind, event_text

ERROR_NAMES = ("E_mpbpe", "E_g-mpbpe", "E_mpjpe")
SIMILARITY_NAMES = ("sim", "A", "B")
PUSH_NAMES = ("fx", "fy", "fz")
TIMING_NAMES = ("tick_ms", "policy_ms")


@dataclass(frozen=True)
class RerunCfg:
    """Where the log goes; ``path`` and a live viewer may be combined."""

    path: Path | None = None
    """.rrd file to write (its folder is created); None: no file."""
    spawn: bool = False
    """Start a rerun viewer process and stream to it."""
    connect: str | None = None
    """Stream to a running viewer at this gRPC URL (e.g. rerun+http://127.0.0.1:9876/proxy)."""
    application_id: str = "switch_app"
    """Rerun application id."""


class RerunLogger:
    """Log one snapshot per tick to a rerun recording (use as a Session tick hook)."""

    def __init__(self, cfg: RerunCfg):
        import rerun as rr

        self.cfg = cfg
        self.rec = rr.RecordingStream(cfg.application_id)
        sinks = []
        if cfg.path is not None:
            Path(cfg.path).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(cfg.path)))
        if cfg.spawn:
            rr.spawn(connect=False)
        if cfg.spawn or cfg.connect:
            sinks.append(rr.GrpcSink(cfg.connect) if cfg.connect else rr.GrpcSink())
        if sinks:
            self.rec.set_sinks(*sinks)
        self._mode: str | None = None
        self._log_series_names()

    def _log_series_names(self) -> None:
        import rerun as rr

        for entity, names in (
            ("errors", ERROR_NAMES),
            ("similarity", SIMILARITY_NAMES),
            ("push", PUSH_NAMES),
            ("timing", TIMING_NAMES),
        ):
            self.rec.log(entity, rr.SeriesLines(names=list(names)), static=True)

    def __call__(self, snap: dict) -> None:
        """Log a snapshot (Session hook signature)."""
        self.log(snap)

    def log(self, snap: dict) -> None:
        """Log errors, similarity, push, timing, events, commands and mode changes of a tick."""
        import rerun as rr

        rec = self.rec
        rec.set_time("sim_time", duration=float(snap.get("t", 0.0)))
        rec.set_time("tick", sequence=int(snap.get("tick", 0)))
        err = snap.get("errors") or {}
        if err:
            rec.log("errors", rr.Scalars(_vector(err, ("mpbpe", "g_mpbpe", "mpjpe"))))
        sched = snap.get("scheduler") or {}
        if sched.get("sim") is not None:
            rec.log("similarity", rr.Scalars(_vector(sched, SIMILARITY_NAMES)))
        push = snap.get("push")
        rec.log("push", rr.Scalars(np.zeros(3) if push is None else np.asarray(push, float)))
        timing = snap.get("timing") or {}
        rec.log("timing", rr.Scalars(_vector(timing, TIMING_NAMES)))
        for ev in snap.get("events") or ():
            level = "WARN" if "stop" in event_kind(ev).lower() else "INFO"
            rec.log("events", rr.TextLog(event_text(ev), level=level))
        for name in snap.get("commands") or ():
            rec.log("commands", rr.TextLog(str(name)))
        mode = sched.get("mode")
        if mode is not None and mode != self._mode:
            self._mode = str(mode)
            rec.log("scheduler/mode", rr.TextLog(self._mode))

    def close(self) -> None:
        """Flush and close the sinks (the .rrd file is complete afterwards)."""
        self.rec.flush()
        self.rec.disconnect()


def _vector(d: dict, keys: tuple[str, ...]) -> np.ndarray:
    return np.array([float(d.get(k, np.nan)) for k in keys])


def read_rrd(path: Path) -> dict[str, list[dict]]:
    """Read an .rrd back: entity path -> rows ``{column: value}`` (temporal data only).

    ``sim_time`` comes back in seconds; rerun's own ``log_time`` and row ids are dropped.
    """
    import pyarrow as pa
    from rerun.chunk import RrdReader

    out: dict[str, list[dict]] = {}
    for chunk in RrdReader(str(path)).stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        cols = {}
        for name, col in zip(batch.schema.names, batch.columns, strict=True):
            if name.startswith("rerun.controls") or name == "log_time":
                continue
            if pa.types.is_duration(col.type):  # ns -> s
                cols[name] = [
                    None if v is None else v / 1e9 for v in col.cast(pa.int64()).to_pylist()
                ]
            else:
                cols[name] = col.to_pylist()
        rows = out.setdefault(chunk.entity_path, [])
        rows.extend({k: v[i] for k, v in cols.items()} for i in range(chunk.num_rows))
    return out
