"""The web app on a live Runtime: GUI controls reach the scheduler, a real Chromium drives the page,
the port is freed on stop, the rerun log holds the run, headless mode and the CLI report."""

from __future__ import annotations

import base64
import io
import json
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from switch_app import paths
from switch_app.app.headless import HeadlessCfg, parse_script, run_headless
from switch_app.app.logging import RerunCfg, RerunLogger, read_rrd
from switch_app.app.scene import SceneCfg
from switch_app.app.server import App, ServerCfg
from switch_app.app.session import Session, heading_yaw
from switch_app.eval.runtime import Reset, Runtime
from switch_app.motion.builtin import builtin_library

CHROMIUM = Path("/usr/bin/chromium")
ARTIFACTS = paths.REPO_ROOT / "test-artifacts"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
DEFAULT_POLICY = paths.POLICIES_DIR / "default" / "checkpoint.pt"


class Live:
    """The module's one Runtime, Session, rerun log and App, and what the ticks applied."""

    def __init__(self, tmp: Path):
        self.runtime = Runtime(builtin_library())
        self.session = Session(self.runtime)
        self.rrd = tmp / "live.rrd"
        self.logger = RerunLogger(RerunCfg(path=self.rrd))
        self.applied: list[str] = []
        # Every skill request, uncapped: Session.events() keeps only the last 200 events, and a
        # fall after a push fills it, so counting its entries cannot show a new request.
        self.requested: list[str] = []
        self.session.hooks += [self.logger, self._record]
        self.session.pause()
        # No shadows: the software renderer of a GPU-less CI draws the page several times faster.
        scene = SceneCfg(shadows=False)
        self.app = App(self.session, ServerCfg(port=0, scene=scene)).start()

    def _record(self, snap: dict) -> None:
        self.applied.extend(snap.get("commands", ()))
        events = snap.get("events") or ()
        self.requested.extend(e["skill"] for e in events if e.get("type") == "switch_requested")

    def run_ticks(self, n: int, timeout: float = 20.0) -> dict:
        """Step the paused session ``n`` ticks and wait for them."""
        target = self.session.ticks + n
        self.session.step(n)
        deadline = time.time() + timeout
        while self.session.ticks < target and time.time() < deadline:
            time.sleep(0.005)
        assert self.session.ticks >= target, "session thread did not tick"
        return self.session.snapshot()

    def events(self, kind: str) -> list[dict]:
        return [e for e in self.session.events() if e.get("type") == kind]


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    lv = Live(tmp_path_factory.mktemp("app"))
    yield lv
    lv.app.stop()
    lv.logger.close()


def wait_for(cond, timeout: float, what: str):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = cond()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def test_skill_button_reaches_the_scheduler(live):
    live.app.panels["skills"].handles["walk"].value = True  # what a click does server-side
    snap = live.run_ticks(3)
    assert "RequestSkill" in live.applied
    assert snap["scheduler"]["commanded_skill"] == "walk"
    req = live.events("switch_requested")
    assert req and req[-1]["skill"] == "walk"
    assert live.events("path_installed")[-1]["t"] >= req[-1]["t"]  # the scheduler planned


def test_push_button_pushes_the_torso_in_world_frame(live):
    handles = live.app.panels["push"].handles
    handles["force"].value = 400.0
    yaw = heading_yaw(live.session.snapshot()["qpos"][3:7])
    handles["front"].value = True
    snap = live.run_ticks(1)
    assert snap["push"] is not None
    # from the front: along -heading, 400 N
    np.testing.assert_allclose(
        snap["push"][:2], -400 * np.array([np.cos(yaw), np.sin(yaw)]), atol=1e-6
    )
    live.app.render_once()
    assert live.app.scene.arrow.visible
    live.run_ticks(15)  # 0.2 s default duration is over
    live.app.render_once()
    assert live.session.snapshot()["push"] is None and not live.app.scene.arrow.visible


def test_planner_estop_reset_controls(live):
    ctrl = live.app.panels["control"].handles
    ctrl["planner"].value = "nearest neighbour"
    assert live.run_ticks(1)["scheduler"]["planner"] == "nn"
    ctrl["planner"].value = "graph search"
    ctrl["estop"].value = True
    assert live.run_ticks(1)["scheduler"]["mode"] == "estop"
    assert live.events("estop")
    ctrl["reset"].value = True
    live.run_ticks(1)
    assert "Reset" in live.applied


def test_view_controls_ghost_and_all_edges(live):
    view, graph = live.app.panels["view"].handles, live.app.graph_view
    assert graph.edges_drawn == min(graph.cfg.max_edges, live.runtime.graph.num_transitions)
    view["all_edges"].value = True
    assert graph.edges_drawn == live.runtime.graph.num_transitions  # planning never subsamples
    view["all_edges"].value = False
    view["ghost"].value = "hidden"
    live.app.render_once()
    assert live.app.scene.ghost_mode == "hidden"
    assert not any(h.visible for _, h in live.app.scene.ghost)
    view["ghost"].value = "beside"
    live.app.render_once()
    assert all(h.visible for _, h in live.app.scene.ghost)


def test_concurrent_callbacks_only_enqueue(live):
    """Many tabs pressing at once: every press becomes one queued command, nothing ticks."""
    button = live.app.panels["skills"].handles["stand"]
    ticks, before = live.session.ticks, len(live.applied)

    def press():
        for _ in range(10):
            button.value = True

    threads = [threading.Thread(target=press) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert live.session.ticks == ticks
    live.run_ticks(1)
    assert live.applied[before:].count("RequestSkill") == 80


@pytest.mark.skipif(
    not CHROMIUM.exists(), reason="/usr/bin/chromium missing (apt-get install -y chromium)"
)
def test_browser_renders_robot_and_clicks_reach_runtime(live):
    from PIL import Image

    sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright
    live.session.submit(Reset())
    live.session.pause(False)
    profile = tempfile.mkdtemp(prefix="switch-chromium-")
    ARTIFACTS.mkdir(exist_ok=True)
    try:
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(
                profile, executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS,
                viewport={"width": 880, "height": 560},
            )  # fmt: skip
            page = ctx.new_page()
            page.goto(live.app.url)
            page.wait_for_selector("canvas", timeout=60_000)
            wait_for(lambda: live.app.server.get_clients(), 30, "the browser to connect")
            page.get_by_role("button", name="kick").wait_for(timeout=60_000)
            cdp = ctx.new_cdp_session(page)
            n_req = len(live.requested)
            _click(page, "kick")
            wait_for(lambda: len(live.requested) > n_req, 30, "kick to arrive")
            assert live.requested[-1] == "kick"
            assert live.session.snapshot()["scheduler"]["commanded_skill"] == "kick"
            pushes = live.applied.count("Push")
            _click(page, "push left")
            wait_for(lambda: live.applied.count("Push") > pushes, 30, "the push to arrive")
            live.session.pause()
            assert _robot_drawn(live, cdp, timeout=120.0) > 1500
            page.evaluate(  # the "software WebGL" notice would cover the view
                "document.querySelectorAll('.mantine-Notification-closeButton')"
                ".forEach(b => b.click())"
            )
            (ARTIFACTS / "app_browser.png").write_bytes(_png(cdp))
            # A second tab on the same server: both are clients of one runtime, and a press
            # in either reaches it (the viser server broadcasts one shared scene).
            live.session.pause(False)
            second = ctx.new_page()
            second.goto(live.app.url)
            wait_for(lambda: len(live.app.server.get_clients()) >= 2, 60, "a second client")
            second.get_by_role("button", name="walk").wait_for(timeout=60_000)
            n_req = len(live.requested)
            _click(second, "walk")
            wait_for(lambda: len(live.requested) > n_req, 60, "the second tab")
            page.bring_to_front()  # a background tab's timers are throttled: its press can lag
            _click(page, "dance")
            wait_for(lambda: len(live.requested) >= n_req + 2, 60, "both tabs")
            got = live.requested[n_req:]
            assert sorted(got[:2]) == ["dance", "walk"]
            assert live.session.snapshot()["scheduler"]["commanded_skill"] == got[1]
            live.session.pause()
            ctx.close()
        assert Image.open(ARTIFACTS / "app_browser.png").size == (880, 560)
    finally:
        live.session.pause()
        shutil.rmtree(profile, ignore_errors=True)


def _click(page, label: str) -> None:
    # A DOM click: the software-rendered page is too busy for Playwright's actionability waits.
    page.evaluate(
        "l => [...document.querySelectorAll('button')]"
        ".find(b => b.textContent.trim() == l).click()",
        label,
    )


def _robot_drawn(live: Live, cdp, timeout: float) -> int:
    """Wait until lifting the robot's meshes 0.4 m (server-side) changes the rendered page and
    putting them back restores it; return the pixels the lift changed.

    The software-rendered page draws ~1 frame/s here and loads its meshes for many seconds, so
    each state is awaited, and the restore check rules out that a mesh load, not the lift,
    changed the page. (Toggling the batched meshes' visibility trips a viser colour glitch.)
    """
    scene, app = live.app.scene, live.app
    deadline = time.time() + timeout
    while time.time() < deadline:
        app.render_once()
        before = _stable_shot(cdp)
        d = scene.data
        scene.mj.update_from_arrays(
            d.xpos[None] + scene.offset + [0.0, 0.0, 0.4], d.xmat.reshape(1, -1, 3, 3)
        )
        moved = _poll(lambda b=before: _changed(b, _shot(cdp)), 15.0)
        app.render_once()
        # The restore shows up as slowly as the lift: 6 s here failed under load (the page
        # had come back by the next shot), and the test was flaky for two sessions.
        if moved and _poll(lambda b=before: not _changed(b, _shot(cdp), min_px=200), 15.0):
            return moved
    ARTIFACTS.mkdir(exist_ok=True)
    shot = ARTIFACTS / "app_browser_no_robot.png"
    shot.write_bytes(_png(cdp))
    raise AssertionError(f"the robot never showed up in the page within {timeout} s (see {shot})")


def _poll(cond, timeout: float):
    """Return the first truthy ``cond()`` within ``timeout`` s, else None."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = cond()
        if value:
            return value
    return None


def _stable_shot(cdp, settle: float = 6.0, timeout: float = 30.0) -> np.ndarray:
    """Return a shot once the page has shown the same for ``settle`` s.

    The same to within 8 levels a pixel. The page keeps changing for tens of seconds after
    it loads (it fades in, in steps seconds apart), and a shot taken before it settled failed
    the restore check below and cost a second lift, 25-35 s (session 17).
    """
    prev, since = _shot(cdp), time.time()
    deadline = since + timeout
    while time.time() < deadline:
        cur = _shot(cdp)
        if _changed(prev, cur, min_px=50, tol=8):
            prev, since = cur, time.time()
        elif time.time() - since >= settle:
            return cur
    return prev


def _changed(a: np.ndarray, b: np.ndarray, min_px: int = 1500, tol: int = 40) -> int:
    """Pixels off by more than ``tol`` levels between two shots, or 0 when fewer than
    ``min_px`` are."""
    n = int(np.any(np.abs(a.astype(int) - b.astype(int)) > tol, axis=-1).sum())
    return n if n >= min_px else 0


def _png(cdp) -> bytes:
    # CDP capture: Playwright's page.screenshot waits for extra frames, seconds each here.
    return base64.b64decode(cdp.send("Page.captureScreenshot", {"format": "png"})["data"])


def _shot(cdp) -> np.ndarray:
    from PIL import Image

    img = Image.open(io.BytesIO(_png(cdp))).convert("RGB")
    return np.asarray(img)[:, : int(img.width * 0.55)]  # the 3D view, left of the panel


def test_stop_frees_port_and_rrd_holds_the_run(live):
    port = live.app.port
    live.app.stop()
    with socket.socket() as sock:
        # SO_REUSEADDR as every server sets it: the bind then fails only while a socket still
        # listens on the port (the browser's closed connections may sit in TIME_WAIT).
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(("127.0.0.1", port))
        sock.listen()
    live.logger.close()
    data = read_rrd(live.rrd)
    assert len(data["/errors"]) == live.session.ticks
    assert all(len(r["Scalars:scalars"]) == 3 for r in data["/errors"])
    texts = " ".join(r["TextLog:text"][0] for r in data["/events"])
    for kind in ("switch_requested", "path_installed", "estop"):
        assert kind in texts
    pushes = np.array([r["Scalars:scalars"] for r in data["/push"]])
    norms = {round(float(n)) for n in np.linalg.norm(pushes, axis=1) if n > 0}
    assert norms and norms <= {400, 500}  # the GUI push (400 N) and the browser's (500 N)


def test_headless_script_on_the_runtime(live):
    session = Session(live.runtime)
    session.submit(Reset())
    script = parse_script("0:walk,1.5:push_back,3:kick", session.skill_names)
    report = run_headless(session, script, HeadlessCfg(duration=4.0))
    json.dumps(report)  # plain data
    assert report["ticks"] == 200 and report["real_time_factor"] > 0
    walk, push, kick = report["commands"]
    assert walk["path_installed"] and "switch_requested" in walk["events"]  # the scheduler acted
    assert walk["reached"] and walk["reach_time_s"] < 1.5
    assert push["kind"] == "push" and np.linalg.norm(push["force"]) == pytest.approx(500.0)
    # whether the PD-only robot survives the push is physics; the report must say either way
    assert isinstance(push["fell"], bool) and isinstance(kick["reached"], bool)
    assert set(report["mean_errors"]) == {"mpbpe", "g_mpbpe", "mpjpe"}


def test_cli_headless_json(capsys, tmp_path):
    from switch_app.cli.app import main

    policy = str(DEFAULT_POLICY) if DEFAULT_POLICY.is_file() else "none"
    rrd = tmp_path / "cli.rrd"
    args = ["--headless", "--script", "0:kick,3:push_front,6:dance", "--duration", "8", "--json"]
    main([*args, "--policy", policy, "--rerun", str(rrd)])
    report = json.loads(capsys.readouterr().out)
    assert report["policy"] == (policy if policy != "none" else "none")
    assert [c["command"] for c in report["commands"]] == ["kick", "push_front", "dance"]
    kick, push, dance = report["commands"]
    assert kick["path_installed"] and push["kind"] == "push"
    assert dance["kind"] == "skill" and isinstance(dance["reached"], bool)
    for key in ("falls", "estops", "recoveries", "mean_errors", "real_time_factor"):
        assert key in report
    assert report["ticks"] == 400 and rrd.is_file()
    assert len(read_rrd(rrd)["/errors"]) == 400
