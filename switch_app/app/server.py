"""The web app: viser server, robot scene, skill graph and panels over a Session (layer: app).

Threads: the Session thread ticks the Runtime; this module's render thread reads the latest
snapshot at ``render_hz`` and pushes poses, graph cursor, plots and status in one atomic
batch; viser's pool runs the GUI callbacks, which only enqueue intents. Every browser tab
sees the same simulation. ``App.stop()`` stops the render loop, the session and the server,
and frees the port.
"""

from __future__ import annotations

import threading
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from switch_app.app.graph_view import GraphView, GraphViewCfg
from switch_app.app.panels import (
    Panel,
    build_control_panel,
    build_plot_panel,
    build_push_panel,
    build_skill_panel,
    build_status_panel,
    build_view_panel,
)
from switch_app.app.scene import RobotScene, SceneCfg
from switch_app.app.session import Session


@dataclass(frozen=True)
class ServerCfg:
    """Web server and render-loop settings."""

    host: str = "127.0.0.1"
    """Interface to bind; 0.0.0.0 exposes the app to the network (an explicit choice)."""
    port: int = 8080
    """Port to bind; when it is taken viser binds the next free one (``App.url`` tells)."""
    render_hz: float = 30.0
    """Scene update rate, Hz."""
    push_magnitude: float = 500.0
    """Initial push force, N."""
    scene: SceneCfg = field(default_factory=SceneCfg)
    """Robot, ghost and camera look."""
    graph: GraphViewCfg = field(default_factory=GraphViewCfg)
    """Skill-graph board look and edge subsample."""
    board_position: tuple[float, float, float] = (-2.13, 0.32, 1.5)
    """Skill-graph board origin (first frame of the bottom skill) relative to the robot, m:
    behind and above the robot and its ghost, so neither hides it."""
    board_yaw_deg: float = 41.0
    """Yaw of the board's time axis, degrees (faces the initial camera)."""


class App:
    """A running web app: server, scene, graph view, panels and the render loop."""

    def __init__(self, session: Session, cfg: ServerCfg = ServerCfg()):
        import viser

        self.session, self.cfg = session, cfg
        self.server = viser.ViserServer(host=cfg.host, port=cfg.port, verbose=False)
        self.server.gui.configure_theme(
            control_width="large", show_logo=False, show_share_button=False
        )
        rt = session.runtime
        self.scene = RobotScene(self.server, rt.env.model, cfg.scene)
        half = np.deg2rad(cfg.board_yaw_deg) / 2.0
        self.graph_view = GraphView(
            self.server,
            rt.graph,
            cfg.graph,
            position=cfg.board_position,
            wxyz=(float(np.cos(half)), 0.0, 0.0, float(np.sin(half))),
        )
        self.stats = {"render_hz": 0.0, "render_ms": 0.0, "frames": 0}
        self.panels = self._build_panels()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._stopped = False
        self._last_key: tuple | None = None
        self.render_error: str | None = None

    def _build_panels(self) -> dict[str, Panel]:
        s, server = self.session, self.server
        panels = {"status": build_status_panel(server, s, self.stats)}
        tabs = server.gui.add_tab_group()
        with tabs.add_tab("Drive"):
            panels["skills"] = build_skill_panel(server, s)
            panels["push"] = build_push_panel(server, s, self.cfg.push_magnitude)
            panels["control"] = build_control_panel(server, s)
        with tabs.add_tab("Plots"):
            panels["plots"] = build_plot_panel(server, s)
        with tabs.add_tab("View"):
            panels["view"] = build_view_panel(server, self.scene, self.graph_view)
        return panels

    @property
    def port(self) -> int:
        """The port actually bound."""
        return self.server.get_port()

    @property
    def url(self) -> str:
        """The page's URL."""
        host = self.cfg.host if self.cfg.host not in ("0.0.0.0", "::") else "localhost"
        return f"http://{host}:{self.port}"

    def render_once(self, force: bool = True) -> bool:
        """Push the latest snapshot to the scene and panels (one atomic batch).

        With ``force=False`` nothing is sent while the tick and the view settings are unchanged
        (paused), so idle browsers do not redraw; returns whether anything was sent.
        """
        snap = self.session.snapshot()
        key = (snap.get("tick"), self.scene.ghost_mode, self.session.paused, self.session.speed)
        if not force and key == self._last_key:
            return False
        self._last_key = key
        with self.server.atomic():
            self.scene.update(snap)
            self.graph_view.update(snap)
            for panel in self.panels.values():
                panel.update(snap)
        return True

    def start(self) -> App:
        """Start the session thread and the render loop; return self."""
        self.render_once()
        self.session.start()
        self._stop.clear()
        self._thread = threading.Thread(target=self._render_loop, name="switch-render", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop rendering, the session and the server (the port is free afterwards; idempotent)."""
        if self._stopped:
            return
        self._stopped = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        self.session.stop()
        self.server.stop()

    def _render_loop(self) -> None:
        period = 1.0 / self.cfg.render_hz
        next_t, window_t, frames = time.perf_counter(), time.perf_counter(), 0
        while not self._stop.is_set():
            t0 = time.perf_counter()
            sent = False
            try:
                sent = self.render_once(force=False)
            except Exception:  # noqa: BLE001 - a bad frame must not end the page
                if self.render_error is None:
                    self.render_error = traceback.format_exc()
                    print(f"switch-app: render failed (continuing):\n{self.render_error}")
            if sent:
                frames += 1
                self.stats["frames"] += 1
                self.stats["render_ms"] = (time.perf_counter() - t0) * 1e3
            if t0 - window_t >= 1.0:
                self.stats["render_hz"] = frames / (t0 - window_t)
                window_t, frames = t0, 0
            next_t += period
            delay = next_t - time.perf_counter()
            if delay < -period:  # fell behind: skip frames rather than burst
                next_t = time.perf_counter()
            self._stop.wait(max(0.0, delay))
