"""GUI panels of the web app, one build function per panel, and pure helpers (layer: app).

Every callback only enqueues an intent on the Session (a Runtime command or a flag); the
session thread applies it at the next tick. Each ``build_*_panel`` returns a :class:`Panel`
whose ``update(snap)`` the render loop calls; updates only send what changed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from switch_app.app.session import HISTORY_FIELDS, PUSH_DIRECTIONS, Session, event_text
from switch_app.eval.runtime import EStop, Release, Reset, SetPlanner, SwitchSkill

PLANNERS = {"graph search": "graph", "nearest neighbour": "nn"}
"""Planner dropdown label -> Runtime planner name."""
MODE_STYLE = {
    "tracking": ("#2f9e44", "TRACKING"),
    "transitioning": ("#f08c00", "TRANSITIONING"),
    "buffer": ("#e8b100", "BUFFER"),
    "estop": ("#e03131", "E-STOP"),
    "recovering": ("#9c36b5", "RECOVERING"),
}
"""Scheduler mode -> (badge colour, label) in the status panel."""


@dataclass
class Panel:
    """The handles of one panel and the function that refreshes it from a snapshot."""

    handles: dict[str, object] = field(default_factory=dict)
    update: Callable[[dict], None] = lambda snap: None


# --- pure helpers ---------------------------------------------------------------------------
def commanded_skill(sched: dict) -> str | None:
    """Return the commanded target skill of a scheduler snapshot."""
    for key in ("commanded", "commanded_skill", "target", "target_skill"):
        if sched.get(key):
            return str(sched[key])
    return None


def mode_of(sched: dict) -> str:
    """Return the scheduler mode normalised to a ``MODE_STYLE`` key (or as given)."""
    mode = str(sched.get("mode") or "unknown").lower().replace("-", "").replace("_", "")
    return {"emergencystop": "estop", "estopped": "estop", "recovery": "recovering"}.get(mode, mode)


def skill_button_colours(
    skills: tuple[str, ...], current: str | None, commanded: str | None
) -> dict[str, str | None]:
    """Colour per skill button: current skill green, a pending commanded target orange."""
    out: dict[str, str | None] = dict.fromkeys(skills)
    if commanded in out:
        out[commanded] = "orange"
    if current in out:
        out[current] = "green"
    return out


def mode_badge_html(sched: dict) -> str:
    """Return the scheduler mode as a coloured HTML badge."""
    colour, label = MODE_STYLE.get(mode_of(sched), ("#868e96", mode_of(sched).upper()))
    return (
        f'<div style="background:{colour};color:white;font-weight:700;text-align:center;'
        f'padding:6px;border-radius:6px;letter-spacing:0.08em">{label}</div>'
    )


def status_markdown(snap: dict, session_info: dict, events: list[dict]) -> str:
    """Render the status panel: current/commanded skill, errors, timing, last events."""
    sched = snap.get("scheduler") or {}
    cur = sched.get("current") or {}
    err = snap.get("errors") or {}
    lines = [
        f"skill **{snap.get('ref_skill', '?')}** · frame {cur.get('frame', snap.get('ref_frame'))}"
        f" · κ {snap.get('kappa', 0)}",
        f"target **{commanded_skill(sched) or '-'}** · planner `{sched.get('planner', '?')}`"
        + (" · **stalled**: the reference leads" if sched.get("stalled") else ""),
        f"E_mpbpe {_num(err.get('mpbpe'))} m · E_mpjpe {_num(err.get('mpjpe'))} rad"
        f" · t {snap.get('t', 0.0):.1f} s",
        f"tick {session_info.get('tick_ms', 0.0):.1f} ms · render "
        f"{session_info.get('render_hz', 0.0):.0f} Hz · ×{session_info.get('speed', 1.0):g}"
        + (" · **paused**" if session_info.get("paused") else ""),
    ]
    if session_info.get("error"):
        lines.append("**session error, paused** (see the terminal)")
    if events:
        lines.append("\n".join(["```", *[event_text(e) for e in events[-4:]], "```"]))
    return "  \n".join(lines)


def _num(v: float | None) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.3f}"


def plot_series(history: np.ndarray, columns: tuple[str, ...]) -> tuple[np.ndarray, ...]:
    """Return uPlot data (t, col...) from a session history; NaN becomes 0 (uPlot wants numbers)."""
    idx = [HISTORY_FIELDS.index(c) for c in ("t", *columns)]
    if len(history) == 0:
        return tuple(np.zeros(1) for _ in idx)
    return tuple(np.nan_to_num(history[:, i].astype(np.float64)) for i in idx)


# --- panels ---------------------------------------------------------------------------------
def build_status_panel(server, session: Session, stats: dict) -> Panel:
    """Mode badge, skills, errors and timing (``stats`` holds render-loop figures)."""
    badge = server.gui.add_html(mode_badge_html({}))
    md = server.gui.add_markdown("starting…")
    last = {"text": "", "badge": ""}

    def update(snap: dict) -> None:
        info = {"tick_ms": session.tick_ms, "speed": session.speed, "paused": session.paused}
        info.update(stats, error=session.error)
        text = status_markdown(snap, info, session.events())
        html = mode_badge_html(snap.get("scheduler") or {})
        if text != last["text"]:
            md.content, last["text"] = text, text
        if html != last["badge"]:
            badge.content, last["badge"] = html, html

    return Panel({"badge": badge, "markdown": md}, update)


def build_skill_panel(server, session: Session) -> Panel:
    """One button per skill; the current skill shows green, a pending target orange.

    A skill no path reaches (``Session.commandable``; roll_over, which starts face down) gets
    a disabled button: the robot enters it only by a recovery.
    """
    buttons = {}
    with server.gui.add_folder("Skills"):
        for name in session.skill_names:
            if name in session.commandable:
                button = server.gui.add_button(name, hint=f"Switch to '{name}'")
            else:
                hint = f"No path from the initial skill reaches '{name}': a recovery enters it"
                button = server.gui.add_button(name, hint=hint, disabled=True)
            button.on_click(lambda _, n=name: session.submit(SwitchSkill(n)))
            buttons[name] = button
    shown: dict[str, str | None] = dict.fromkeys(session.skill_names)

    def update(snap: dict) -> None:
        want = skill_button_colours(
            session.skill_names, snap.get("ref_skill"), commanded_skill(snap.get("scheduler") or {})
        )
        for name, colour in want.items():
            if shown[name] != colour:
                buttons[name].color, shown[name] = colour, colour

    return Panel(dict(buttons), update)


def build_push_panel(server, session: Session, magnitude: float = 500.0) -> Panel:
    """Push buttons (front/back/left/right of the robot) with magnitude and duration sliders."""
    with server.gui.add_folder("Push"):
        force = server.gui.add_slider("force (N)", 50.0, 1500.0, 10.0, magnitude)
        duration = server.gui.add_slider("duration (s)", 0.02, 1.0, 0.02, 0.2)
        handles = {"force": force, "duration": duration}
        for side in PUSH_DIRECTIONS:
            button = server.gui.add_button(f"push {side}", hint=f"Push the torso from the {side}")
            button.on_click(lambda _, s=side: session.push(s, force.value, duration.value))
            handles[side] = button
    return Panel(handles)


def build_control_panel(server, session: Session) -> Panel:
    """E-stop and its release, reset, pause/step, planner choice and speed."""
    with server.gui.add_folder("Control"):
        estop = server.gui.add_button("E-STOP", color="red", hint="Damping until released")
        release = server.gui.add_button("release e-stop", hint="Recover once the robot is still")
        reset = server.gui.add_button("reset", hint="Back to the initial skill")
        pause = server.gui.add_checkbox("pause", initial_value=session.paused)
        step = server.gui.add_button("step", hint="One control tick while paused")
        planner = server.gui.add_dropdown("planner", tuple(PLANNERS), initial_value="graph search")
        speed = server.gui.add_slider("speed ×", 0.1, 4.0, 0.1, session.speed)
    estop.on_click(lambda _: session.submit(EStop()))
    release.on_click(lambda _: session.submit(Release()))
    reset.on_click(lambda _: session.submit(Reset()))
    pause.on_update(lambda _: session.pause(bool(pause.value)))
    step.on_click(lambda _: session.step(1))
    planner.on_update(lambda _: session.submit(SetPlanner(PLANNERS[planner.value])))
    speed.on_update(lambda _: session.set_speed(float(speed.value)))
    handles = {"estop": estop, "release": release, "reset": reset, "pause": pause, "step": step}
    handles.update(planner=planner, speed=speed)
    return Panel(handles)


def build_view_panel(server, scene, graph_view) -> Panel:
    """Ghost placement, skill-graph visibility and the all-edges toggle."""
    with server.gui.add_folder("View"):
        ghost = server.gui.add_dropdown(
            "reference ghost", ("beside", "overlay", "hidden"), initial_value=scene.ghost_mode
        )
        show_graph = server.gui.add_checkbox("skill graph", initial_value=True)
        all_edges = server.gui.add_checkbox("all edges", initial_value=False)
        drawn = server.gui.add_markdown(_edges_text(graph_view, graph_view.edges_drawn))
    ghost.on_update(lambda _: setattr(scene, "ghost_mode", ghost.value))
    show_graph.on_update(lambda _: setattr(graph_view.root, "visible", bool(show_graph.value)))

    def _toggle_edges(_) -> None:
        drawn.content = _edges_text(graph_view, graph_view.show_all_edges(bool(all_edges.value)))

    all_edges.on_update(_toggle_edges)
    return Panel({"ghost": ghost, "graph": show_graph, "all_edges": all_edges})


def _edges_text(graph_view, n: int) -> str:
    g = graph_view.graph
    return f"{g.num_nodes} nodes · {n} of {g.num_transitions} cross-skill edges drawn"


def build_plot_panel(server, session: Session, every: int = 3) -> Panel:
    """Live uPlot charts of E_mpbpe / E_g-mpbpe / E_mpjpe and of sim against A and B."""
    err_cols, sim_cols = ("mpbpe", "g_mpbpe", "mpjpe"), ("sim", "A", "B")
    with server.gui.add_folder("Plots"):
        errors = server.gui.add_uplot(
            plot_series(session.history(), err_cols),
            _series(
                ("E_mpbpe (m)", "#1f77b4"),
                ("E_g-mpbpe (m)", "#2ca02c"),
                ("E_mpjpe (rad)", "#d62728"),
            ),
            title="tracking errors",
            aspect=2.0,
            scales={"x": {"time": False}},
        )
        sim = server.gui.add_uplot(
            plot_series(session.history(), sim_cols),
            _series(("sim", "#9467bd"), ("A (attach)", "#2ca02c"), ("B (e-stop)", "#d62728")),
            title="similarity vs A, B",
            aspect=2.0,
            scales={"x": {"time": False}},
        )
    count = {"n": 0}

    def update(snap: dict) -> None:
        count["n"] += 1
        if count["n"] % every:  # ~10 Hz at a 30 Hz render loop
            return
        hist = session.history()
        errors.data = plot_series(hist, err_cols)
        sim.data = plot_series(hist, sim_cols)

    return Panel({"errors": errors, "similarity": sim}, update)


def _series(*named: tuple[str, str]) -> tuple[dict, ...]:
    """Return uPlot series: the x axis (sim time) then one line per (label, colour)."""
    return ({"label": "t (s)"}, *({"label": n, "stroke": c, "width": 1.5} for n, c in named))
