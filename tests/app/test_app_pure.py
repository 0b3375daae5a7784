"""App logic without a live Runtime: graph view data, pushes, ghost, panel text, rerun, script."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import make_large_graph

from switch_app.app import graph_view as gv
from switch_app.app.headless import check_reachable, parse_script
from switch_app.app.logging import RerunCfg, RerunLogger, read_rrd
from switch_app.app.panels import (
    mode_badge_html,
    mode_of,
    plot_series,
    skill_button_colours,
    status_markdown,
)
from switch_app.app.scene import display_model, follow_offset, ghost_qpos, push_arrow
from switch_app.app.session import Session, heading_yaw, history_row, push_force
from switch_app.eval.runtime import Push, SwitchSkill
from switch_app.graph import GraphCfg, make_graph
from switch_app.graph.planners import Segment

SKILLS = ("stand", "walk", "kick")


def hand_graph():
    """Skills a = nodes 0..3, b = nodes 4..6; hop 0 -> 5 with 2 buffers (nodes 7, 8), hop 2 -> 4."""
    return make_graph(
        ("a", "b"), [4, 3], None, src=[0, 2], dst=[5, 4], distance=[2.0, 6.0],
        cfg=GraphCfg(), num_buffers=[2, 0],
    )  # fmt: skip


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def snapshot(t=0.0, skill="stand", mode="tracking", events=(), push=None, qpos=None):
    q = np.zeros(36) if qpos is None else qpos
    q[3] = 1.0 if qpos is None else q[3]
    return {
        "t": t, "tick": int(round(t / 0.02)), "qpos": q, "ref_qpos": q.copy(), "ref_skill": skill,
        "ref_frame": 0, "kappa": 0, "errors": {"mpbpe": 0.05, "g_mpbpe": 0.1, "mpjpe": 0.2},
        "push": push, "events": list(events), "timing": {"tick_ms": 3.0, "policy_ms": 0.5},
        "scheduler": {"mode": mode, "commanded_skill": skill, "sim": 1.5, "A": 6.0, "B": 14.0,
                      "planner": "graph", "current": {"node": 0, "frame": 0}},
    }  # fmt: skip


class FakeRuntime:
    """Records commands; ticks advance time and echo the applied commands as events."""

    def __init__(self):
        self.library = SimpleNamespace(skill_names=SKILLS)
        self.env = SimpleNamespace(cfg=SimpleNamespace(dt=0.02))
        self.graph = None
        self.commandable = SKILLS
        self.commands: list = []
        self.t, self.fail = 0.0, False
        self._snap = snapshot()

    def submit(self, command):
        self.commands.append(command)

    def tick(self):
        if self.fail:
            raise RuntimeError("boom")
        self.t += 0.02
        self._snap = snapshot(self.t, events=[{"t": self.t, "type": "tick"}])
        return self._snap

    def snapshot(self):
        return self._snap

    def commandable_skills(self):
        return self.commandable

    def close(self):
        pass


# --- graph view ------------------------------------------------------------------------------
def test_node_layout_hand_computed():
    g = hand_graph()
    cfg = gv.GraphViewCfg(width=3.0, row_gap=0.5)
    p = gv.node_layout(g, cfg)
    assert p.shape == (9, 3)
    # longest skill has 4 frames -> x = frame / 3 * 3.0; row a (k = 0) on top: z = (2 - 1 - 0) * 0.5
    np.testing.assert_allclose(p[:4, 0], [0.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(p[:4, 2], 0.5)
    np.testing.assert_allclose(p[4:7, 2], 0.0)
    # buffers of 0 -> 5 (u = (0, 0.5), v = (1, 0)) at 1/3 and 2/3 of the way
    np.testing.assert_allclose(p[7], [1 / 3, 0, 0.5 - 0.5 / 3], atol=1e-6)
    np.testing.assert_allclose(p[8], [2 / 3, 0, 0.5 - 1.0 / 3], atol=1e-6)
    assert gv.node_colours(g).shape == (9, 3)


def test_path_nodes_accepts_scheduler_tuples_and_segments():
    g = hand_graph()
    assert gv.path_nodes(g, [("a", 1, 2), ("b", 0, 1)]).tolist() == [1, 2, 4, 5]
    segs = [Segment("skill", 0, 0), Segment("buffer", 7, 8), Segment("skill", 5, 6)]
    assert gv.path_nodes(g, segs).tolist() == [0, 7, 8, 5, 6]
    assert gv.path_nodes(g, None).size == 0
    sched = {"path": {"segments": [("a", 0, 3)]}}
    assert gv.scheduler_path(sched) == [("a", 0, 3)]
    layout = gv.node_layout(g)
    assert gv.path_polyline(layout, np.arange(7), 4).shape == (3, 2, 3)  # 4 points, 3 segments


def test_current_node_prefers_scheduler_node():
    g = hand_graph()
    assert gv.current_node(g, {"scheduler": {"current": {"node": 8}}}) == 8
    assert gv.current_node(g, {"scheduler": {}, "ref_skill": "b", "ref_frame": 1}) == 5
    assert gv.current_node(g, {"scheduler": {}}) is None


def test_graph_view_data_scales_to_1e5_nodes():
    """Layout, colours and the edge subsample work on a 100k-node graph (timed in bench_app)."""
    g = make_large_graph(100_000, 40_000)
    assert g.num_nodes >= 100_000
    layout = gv.node_layout(g)
    assert layout.shape == (g.num_nodes, 3) and np.isfinite(layout).all()
    assert len(gv.node_colours(g)) == g.num_nodes
    pick = gv.edge_subsample(g, 1500)
    segs = gv.edge_segments(g, layout, pick)
    assert len(pick) == 1500 and np.all(np.diff(pick) > 0) and segs.shape == (1500, 2, 3)
    assert np.array_equal(pick, gv.edge_subsample(g, 1500))  # fixed subsample, no flicker
    assert len(gv.edge_subsample(g, None)) == g.num_transitions


# --- pushes, ghost, arrow ----------------------------------------------------------------------
def test_push_force_directions_are_world_frame():
    # heading +x: a push from the front acts along -x, from the left along -y (robot's right)
    assert push_force("front", 500, 0.0) == pytest.approx((-500, 0, 0))
    assert push_force("back", 500, 0.0) == pytest.approx((500, 0, 0))
    assert push_force("left", 500, 0.0) == pytest.approx((0, -500, 0))
    assert push_force("right", 500, 0.0) == pytest.approx((0, 500, 0))
    # heading +y (yaw 90 deg): front -> -y, left -> +x
    assert push_force("front", 300, np.pi / 2) == pytest.approx((0, -300, 0), abs=1e-9)
    assert push_force("left", 300, np.pi / 2) == pytest.approx((300, 0, 0), abs=1e-9)
    with pytest.raises(ValueError, match="push direction"):
        push_force("up", 1, 0)
    assert heading_yaw(yaw_quat(0.7)) == pytest.approx(0.7)


def test_ghost_beside_sits_left_of_robot_and_overlay_is_reference():
    robot, ref = np.zeros(36), np.zeros(36)
    robot[:3], robot[3:7] = (1.0, 2.0, 0.75), yaw_quat(np.pi / 2)
    ref[:3], ref[3:7], ref[7:] = (5.0, 5.0, 0.7), yaw_quat(0.3), 0.1
    beside = ghost_qpos(ref, robot, "beside", 0.9)
    np.testing.assert_allclose(beside[:3], [1.0 - 0.9, 2.0, 0.7], atol=1e-9)  # left of +y is -x
    np.testing.assert_allclose(beside[3:], ref[3:])
    np.testing.assert_allclose(ghost_qpos(ref, robot, "overlay", 0.9), ref)
    np.testing.assert_allclose(follow_offset(np.array([1.0, 2.0, 0.7])), [-1.0, -2.0, 0.0])


def test_push_arrow_points_into_the_torso():
    pts = push_arrow(np.array([0.0, 0.0, 1.0]), np.array([-500.0, 0.0, 0.0]), 0.6)
    start, end = pts[0]
    assert end[0] == pytest.approx(0.12) and start[0] == pytest.approx(0.72)  # from the front
    assert np.all(push_arrow(np.zeros(3), np.zeros(3), 0.6) == 0)


# --- panels text -------------------------------------------------------------------------------
def test_panel_helpers():
    colours = skill_button_colours(SKILLS, current="stand", commanded="kick")
    assert colours == {"stand": "green", "walk": None, "kick": "orange"}
    assert mode_of({"mode": "E-Stop"}) == "estop" and mode_of({}) == "unknown"
    assert "E-STOP" in mode_badge_html({"mode": "estop"})
    text = status_markdown(snapshot(skill="walk"), {"tick_ms": 3.0, "paused": True}, [])
    assert "**walk**" in text and "paused" in text and "E_mpbpe 0.050" in text
    assert "stalled" not in text
    stalled = snapshot(skill="get_up")
    stalled["scheduler"]["stalled"] = True
    assert "**stalled**: the reference leads" in status_markdown(stalled, {}, [])
    hist = np.array([[0.0, 1.0, 2.0, 3.0, np.nan, 6.0, 14.0]])
    t, sim, a, b = plot_series(hist, ("sim", "A", "B"))
    assert sim[0] == 0.0 and a[0] == 6.0 and b[0] == 14.0
    np.testing.assert_allclose(history_row(snapshot(t=1.0)), [1.0, 0.05, 0.1, 0.2, 1.5, 6, 14])


# --- session -----------------------------------------------------------------------------------
def test_session_push_uses_current_heading_and_pause_step():
    rt = FakeRuntime()
    q = np.zeros(36)
    q[3:7] = yaw_quat(np.pi / 2)
    rt._snap = snapshot(qpos=q)
    s = Session(rt)
    cmd = s.push("front", 500.0, 0.3)
    assert isinstance(cmd, Push) and cmd.force == pytest.approx((0, -500, 0), abs=1e-9)
    assert rt.commands == [cmd] and cmd.duration == 0.3
    s.pause()
    s.start()
    time.sleep(0.1)
    assert s.ticks == 0
    s.step(3)
    deadline = time.time() + 2
    while s.ticks < 3 and time.time() < deadline:
        time.sleep(0.01)
    time.sleep(0.05)
    assert s.ticks == 3
    s.pause(False)
    time.sleep(0.2)
    s.stop()
    assert s.ticks > 3 and len(s.history()) == s.ticks and len(s.events()) == s.ticks


def test_session_survives_failing_hook_and_tick():
    rt = FakeRuntime()
    s = Session(rt)
    s.hooks.append(lambda snap: 1 / 0)
    s.tick()
    assert s.hooks == []  # the broken hook is dropped, the tick went through
    rt.fail = True
    s.start()
    deadline = time.time() + 2
    while not s.paused and time.time() < deadline:
        time.sleep(0.01)
    s.stop()
    assert s.paused and "boom" in s.error
    assert threading.active_count() >= 1


# --- rerun -------------------------------------------------------------------------------------
def test_rerun_log_layout_read_back(tmp_path):
    path = tmp_path / "run.rrd"
    log = RerunLogger(RerunCfg(path=path))
    snaps = [snapshot(t=0.02 * i) for i in range(50)]
    snaps[10]["events"] = [{"t": 0.2, "type": "switch_requested", "skill": "kick"}]
    snaps[11]["events"] = [{"t": 0.22, "type": "path_installed", "segments": [("kick", 0, 9)]}]
    snaps[20]["events"] = [{"t": 0.4, "type": "estop", "reason": "tracking_diverged"}]
    snaps[30]["scheduler"]["mode"] = "estop"
    for i in range(12, 17):
        snaps[i]["push"] = np.array([-500.0, 0.0, 0.0])
    snaps[12]["commands"] = ["Push"]
    for s in snaps:
        log(s)
    log.close()
    data = read_rrd(path)
    errors = data["/errors"]
    assert len(errors) == 50 and errors[3]["Scalars:scalars"] == pytest.approx([0.05, 0.1, 0.2])
    assert errors[3]["sim_time"] is not None
    assert [r["Scalars:scalars"] for r in data["/similarity"]][0] == pytest.approx([1.5, 6, 14])
    pushes = np.array([r["Scalars:scalars"] for r in data["/push"]])
    assert np.count_nonzero(pushes[:, 0]) == 5 and pushes[:, 0].min() == -500
    texts = [r["TextLog:text"][0] for r in data["/events"]]
    assert any("switch_requested" in t for t in texts) and any("path_installed" in t for t in texts)
    levels = [r["TextLog:level"][0] for r in data["/events"]]
    assert "WARN" in levels  # the e-stop
    assert [r["TextLog:text"][0] for r in data["/scheduler/mode"]] == [
        "tracking",
        "estop",
        "tracking",
    ]
    assert [r["TextLog:text"][0] for r in data["/commands"]] == ["Push"]


# --- headless script ---------------------------------------------------------------------------
def test_parse_script():
    items = parse_script("3:push_front@300, 0:kick,6:estop", SKILLS)
    assert [(i.t, i.token) for i in items] == [(0, "kick"), (3, "push_front@300"), (6, "estop")]
    for bad in ("kick", "x:kick", "1:fly", "1:push_up", "-1:kick"):
        with pytest.raises(ValueError, match="script"):
            parse_script(bad, SKILLS)


def test_a_script_command_no_path_reaches_is_refused():
    script = parse_script("0:walk,1:push_left,2:estop,3:kick", SKILLS)
    check_reachable(script, SKILLS)
    with pytest.raises(ValueError, match="'kick' at 3 s: no path from the initial skill"):
        check_reachable(script, ("stand", "walk"))


def test_gui_buttons_only_enqueue(tmp_path):
    """Pressing panel controls from Python puts commands on the runtime queue (fake runtime)."""
    import viser

    from switch_app.app.panels import build_control_panel, build_push_panel, build_skill_panel

    rt = FakeRuntime()
    s = Session(rt)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        skills = build_skill_panel(server, s)
        push = build_push_panel(server, s)
        ctrl = build_control_panel(server, s)
        skills.handles["kick"].value = True
        push.handles["force"].value = 800.0
        push.handles["left"].value = True
        ctrl.handles["planner"].value = "nearest neighbour"
        ctrl.handles["speed"].value = 2.0
        ctrl.handles["pause"].value = True
        ctrl.handles["estop"].value = True
        names = [type(c).__name__ for c in rt.commands]
        assert names == ["RequestSkill", "Push", "SetPlanner", "EStop"]
        assert rt.commands[0] == SwitchSkill("kick") and rt.commands[2].name == "nn"
        assert rt.commands[1].force == pytest.approx((0, -800, 0))
        assert s.speed == 2.0 and s.paused and s.ticks == 0  # nothing ticked from a callback
        skills.update(snapshot(skill="walk"))
        assert skills.handles["walk"].color == "green"
    finally:
        server.stop()


def test_a_skill_no_path_reaches_gets_a_disabled_button():
    """roll_over-like: no path from the initial skill, so its button is greyed out with a
    hint saying how the robot gets there; the others stay live."""
    import viser

    from switch_app.app.panels import build_skill_panel

    rt = FakeRuntime()
    rt.commandable = ("stand", "walk")
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        skills = build_skill_panel(server, Session(rt))
        assert skills.handles["kick"].disabled and "recovery" in skills.handles["kick"].hint
        assert not skills.handles["walk"].disabled
    finally:
        server.stop()


def test_display_model_draws_fewer_triangles_of_the_same_shapes_and_poses_alike():
    import mujoco
    from scipy.spatial import cKDTree

    from switch_app.robot import default_qpos, load_model

    model = load_model()
    light = display_model(model, 0.1)
    assert light.mesh_facenum.sum() < 0.12 * model.mesh_facenum.sum()
    assert np.all(light.mesh_facenum <= model.mesh_facenum)
    for i in range(model.nmesh):  # each decimated mesh's vertices lie on the full one's
        va, fa = model.mesh_vertadr[i], light.mesh_faceadr[i]
        full = model.mesh_vert[va : va + model.mesh_vertnum[i]]
        fewer = light.mesh_vert[va : va + light.mesh_vertnum[i]]
        off = cKDTree(full).query(fewer)[0]  # to the nearest full-mesh vertex, m
        assert off.max() < 0.03 and off.mean() < 0.003  # found: 2.1 cm, 2.2 mm
        assert light.mesh_face[fa : fa + light.mesh_facenum[i]].max() < len(fewer)
    d, d2 = mujoco.MjData(model), mujoco.MjData(light)
    d.qpos[:] = d2.qpos[:] = default_qpos()
    mujoco.mj_kinematics(model, d)
    mujoco.mj_kinematics(light, d2)
    np.testing.assert_array_equal(d.xpos, d2.xpos)
    assert model.mesh_facenum.sum() == load_model().mesh_facenum.sum()  # the source untouched
    assert display_model(model, 1.0).mesh_facenum.sum() == model.mesh_facenum.sum()
    with pytest.raises(ValueError, match="mesh_detail"):
        display_model(model, 0.0)
