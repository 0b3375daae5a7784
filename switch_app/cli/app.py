"""``switch-app``: the live web app (viser) or, with ``--headless``, a scripted run (layer: cli).

Examples::

    switch-app --policy policies/default/checkpoint.pt          # http://127.0.0.1:8080
    switch-app --policy policies/default --host 0.0.0.0 --port 9000
    switch-app                                                   # no policy: PD + prior, warns
    switch-app --policy ckpt.pt --rerun runs/live.rrd --rerun-spawn
    switch-app --headless --script "0:kick,3:push_front,6:dance" --duration 10 --json

``--policy`` takes a checkpoint file, a run folder holding ``checkpoint.pt``, a run name under
``policies/`` or ``none``. Every tick is logged to rerun (``--rerun PATH``, default
``runs/switch-app/<time>.rrd``; ``--no-log`` turns logging off).
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import tyro

from switch_app import paths
from switch_app.app.headless import HeadlessCfg, check_reachable, parse_script, run_headless
from switch_app.app.logging import RerunCfg, RerunLogger
from switch_app.app.scene import SceneCfg
from switch_app.app.server import App, ServerCfg
from switch_app.app.session import Session, SessionCfg
from switch_app.eval.runtime import Runtime, RuntimeCfg, SetPlanner
from switch_app.graph.config import GraphCfg
from switch_app.motion.clip import MotionError
from switch_app.motion.library import MotionLibrary
from switch_app.motion.manifest import BUILTIN, load_library
from switch_app.policy.policy import Policy, PolicyError

NO_POLICY = "none"


@dataclass(frozen=True)
class AppConfig:
    """Run the Switch web app: a simulated G1 switching skills on the skill graph, live."""

    policy: str | None = None
    """Policy checkpoint (.pt), a run folder with checkpoint.pt, a run name under policies/, or
    'none'. Without one the robot runs PD + balance prior on the reference (zero residual)."""
    motions: str | None = None
    """'builtin', 'builtin-roll' (with roll_over), a library folder or a library.toml file.
    None: the built-in library the policy was trained on ('builtin' without a policy)."""
    host: str = "127.0.0.1"
    """Interface to bind; use 0.0.0.0 to expose the app on the network (explicitly)."""
    port: int = 8080
    """Port; if it is taken, the next free port is used and the printed URL says which."""
    onnx: bool = False
    """Run the policy with ONNX Runtime (policy.onnx beside the checkpoint, exported if missing)."""
    planner: Literal["graph", "nn"] = "graph"
    """Initial planner: global Graph-Search or local Nearest-Neighbour."""
    speed: float = 1.0
    """Initial simulation speed, times real time (web app)."""
    log: bool = True
    """Log every tick to rerun (--no-log: no logging at all)."""
    rerun: Path | None = None
    """.rrd file to write; default runs/switch-app/<YYYYmmdd-HHMMSS>.rrd."""
    rerun_spawn: bool = False
    """Also stream to a rerun viewer started for this run."""
    rerun_connect: str | None = None
    """Also stream to a running rerun viewer at this gRPC URL."""
    headless: bool = False
    """No web server: run --script for --duration sim seconds as fast as possible and report."""
    script: str = ""
    """Headless commands 'T:CMD,...': CMD = a skill, push_front|back|left|right[@N], estop,
    release, reset, planner_graph, planner_nn; T in sim seconds."""
    duration: float = 10.0
    """Headless run length, sim seconds."""
    json: bool = False
    """Headless: print the report as JSON only."""
    render_hz: float = 30.0
    """Web app scene update rate, Hz."""
    scene: SceneCfg = field(default_factory=SceneCfg)
    """Web app look: ghost, shadows, camera, mesh detail (``--scene.mesh-detail 1`` draws the
    G1's full meshes, for a browser with a GPU)."""
    graph: GraphCfg = field(default_factory=GraphCfg)
    """Skill graph the scheduler plans over (hop costs are deployment-only; the policy was
    trained on the default's edges)."""


def resolve_policy(text: str | None) -> Path | None:
    """Return the checkpoint a --policy value names (None for no policy); exit if missing."""
    if text is None or text.strip().lower() == NO_POLICY:
        return None
    path = Path(text)
    if not path.exists() and (paths.POLICIES_DIR / text).is_dir():
        path = paths.POLICIES_DIR / text
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.is_file():
        raise SystemExit(f"switch-app: error: policy file not found: {path}")
    return path


def load_policy_checked(path: Path | None, motions: str | None = None) -> str:
    """Fail fast, naming the file, when a checkpoint cannot be read as a Switch policy.

    Returns the motions to run: ``motions``, or the built-in library the policy was trained
    on where it is None.
    """
    if path is None:
        return motions or BUILTIN
    try:
        policy = Policy.load(path)
        return motions or policy.trained_motions()
    except PolicyError as e:
        raise SystemExit(f"switch-app: error: {e}") from None


def make_runtime(cfg: AppConfig, library: MotionLibrary, ckpt: Path | None) -> Runtime:
    """Build the Runtime with the policy (or none, with a warning) and the initial planner."""
    rt_cfg = RuntimeCfg(use_onnx=cfg.onnx, graph=cfg.graph)
    if ckpt is None:
        default = paths.POLICIES_DIR / "default" / "checkpoint.pt"
        hint = f" (e.g. --policy {default})" if default.is_file() else ""
        print(
            "switch-app: warning: no --policy: the robot runs PD + balance prior on the "
            f"reference with zero residual, not a learned policy{hint}",
            file=sys.stderr,
        )
        runtime = Runtime(library, None, rt_cfg)
    else:
        try:
            runtime = Runtime.from_checkpoint(ckpt, library, rt_cfg)
        except PolicyError as e:
            raise SystemExit(f"switch-app: error: {e}") from None
        if runtime.policy_settings:
            taken = ", ".join(f"{k}={v}" for k, v in runtime.policy_settings.items())
            print(f"switch-app: scheduler settings from the policy: {taken}", file=sys.stderr)
        if note := runtime.library_note():
            print(f"switch-app: note: {note}", file=sys.stderr)
    if cfg.planner != "graph":
        runtime.submit(SetPlanner(cfg.planner))
    return runtime


def make_logger(cfg: AppConfig) -> RerunLogger | None:
    """Open the rerun logger the flags ask for (None with --no-log)."""
    if not cfg.log:
        return None
    path = cfg.rerun or Path("runs/switch-app") / f"{time.strftime('%Y%m%d-%H%M%S')}.rrd"
    return RerunLogger(RerunCfg(path=path, spawn=cfg.rerun_spawn, connect=cfg.rerun_connect))


def run_app(cfg: AppConfig) -> dict | None:
    """Run the web app until Ctrl-C, or the headless script; return the headless report."""
    ckpt = resolve_policy(cfg.policy)  # cheap checks first: a typo fails before the slow load
    motions = load_policy_checked(ckpt, cfg.motions)
    try:
        library = load_library(motions)
        script = parse_script(cfg.script, library.skill_names) if cfg.headless else []
    except (MotionError, ValueError) as e:
        raise SystemExit(f"switch-app: error: {e}") from None
    if cfg.script and not cfg.headless:
        print("switch-app: warning: --script is only used with --headless", file=sys.stderr)
    runtime = make_runtime(cfg, library, ckpt)
    try:
        check_reachable(script, runtime.commandable_skills())
    except ValueError as e:
        runtime.close()
        raise SystemExit(f"switch-app: error: {e}") from None
    session = Session(runtime, SessionCfg(speed=cfg.speed))
    logger = make_logger(cfg)
    if logger is not None:
        session.hooks.append(logger)
    try:
        if cfg.headless:
            return _run_headless(cfg, session, script, logger)
        _serve(cfg, session, logger)
        return None
    finally:
        session.close()
        if logger is not None:
            logger.close()


def _run_headless(cfg: AppConfig, session: Session, script, logger) -> dict:
    report = run_headless(session, script, HeadlessCfg(duration=cfg.duration))
    policy = session.runtime.policy
    report["policy"] = str(policy.source) if policy is not None else NO_POLICY
    report["rerun"] = str(logger.cfg.path) if logger is not None else None
    if cfg.json:
        print(json.dumps(report, indent=2))
    else:
        print(_text_report(report))
    return report


def _text_report(r: dict) -> str:
    lines = [
        f"{r['sim_s']} s sim in {r['wall_s']} s (x{r['real_time_factor']} real time), "
        f"falls {r['falls']}, e-stops {r['estops']}, recoveries {r['recoveries']}",
        f"mean errors {r['mean_errors']}",
    ]
    for c in r["commands"]:
        extra = {k: c[k] for k in ("reached", "reach_time_s", "fell", "recovered") if k in c}
        lines.append(f"  {c['t']:6.2f}s {c['command']:<14} path={c['path_installed']} {extra}")
    return "\n".join(lines)


def _serve(cfg: AppConfig, session: Session, logger) -> None:
    app = App(
        session, ServerCfg(host=cfg.host, port=cfg.port, render_hz=cfg.render_hz, scene=cfg.scene)
    ).start()
    if app.port != cfg.port:
        print(f"switch-app: port {cfg.port} is taken, using {app.port}", file=sys.stderr)
    if cfg.host in ("0.0.0.0", "::"):
        print("switch-app: warning: listening on all interfaces (--host)", file=sys.stderr)
    print(f"switch-app: open {app.url}", flush=True)
    if logger is not None:
        print(f"switch-app: rerun log -> {logger.cfg.path}", flush=True)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        done.wait()
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()


def parse(args: Sequence[str] | None = None) -> AppConfig:
    """Parse ``switch-app`` arguments."""
    return tyro.cli(AppConfig, args=args, prog="switch-app")


def main(args: Sequence[str] | None = None) -> None:
    """Entry point of ``switch-app``: parse, then serve (or run headless)."""
    run_app(parse(args))


if __name__ == "__main__":
    main()
