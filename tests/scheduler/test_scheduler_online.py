"""Online scheduling on the built-in graph with scripted robot states (Problem A triggers)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scheduler_helpers import (
    Clock,
    builtin_setup,
    cmd_target,
    frame_state,
    make_scheduler,
    noisy,
    state_of,
)

from switch_app.motion.library import MotionLibrary
from switch_app.reference.frame import FrameTable, yaw_of
from switch_app.reference.source import ReferenceSource
from switch_app.scheduler import OnlineScheduler

PLANNERS = ["graph", "nn"]


def _root_steps(clock: Clock, n: int):
    """Run n ticks on the reference; return per-tick root xy jumps (m), yaw jumps, modes."""
    xy, yaw, modes = [], [], []
    for _ in range(n):
        clock.tick()
        ref = clock.sched.current()
        xy.append(ref.root_pos_w[0, :2].copy())
        yaw.append(float(yaw_of(ref.root_quat_w[0])))
        modes.append(clock.sched.mode)
    jump = np.linalg.norm(np.diff(np.array(xy), axis=0), axis=1)
    return jump, np.abs(np.diff(np.unwrap(yaw))), modes


def test_frame_table_ids_are_graph_frame_nodes():
    graph, table, _ = builtin_setup()
    np.testing.assert_array_equal(graph.skill_offsets[:-1], table.skill_start)
    assert graph.num_frames == table.num_frames and graph.num_nodes > graph.num_frames


def test_reset_starts_at_frame_0_of_the_initial_skill():
    s = make_scheduler()
    assert isinstance(s, ReferenceSource) and s.num_envs == 1
    ref = s.current()
    assert ref.frame.tolist() == [0] and ref.kappa.tolist() == [0]
    assert s.mode == "tracking" and not s.damping and s.finished().tolist() == [False]


@pytest.mark.parametrize("planner", PLANNERS)
def test_init_attaches_on_the_robot_root(planner):
    s = make_scheduler(planner=planner)
    qpos, qvel = frame_state("stand", 0, yaw=1.0, xy=(3.0, -1.0))
    s.observe(qpos, qvel, 0.0)
    ref = s.current()
    np.testing.assert_allclose(ref.root_pos_w[0, :2], qpos[:2], atol=1e-4)
    np.testing.assert_allclose(yaw_of(ref.root_quat_w[0]), 1.0, atol=1e-4)
    ev = [e for e in s.drain_events() if e["type"] == "path_installed"]
    assert ev[-1]["trigger"] == "init" and ev[-1]["entry_check"] == "attach"


def _frames(skill: str) -> int:
    """Frames of a built-in skill (the clip lengths change when the library is re-authored)."""
    return builtin_setup()[1].library[skill].num_frames


@pytest.mark.parametrize("planner", PLANNERS)
def test_command_kick_from_stand_ends_in_kicks_prefix(planner):
    s = make_scheduler(planner=planner)
    c = Clock(s)
    c.run(30)
    s.command("kick")
    c.run(2)
    path = c.of("path_installed")[-1]
    assert path["trigger"] == "command" and path["target"] == cmd_target("kick")
    skill, first, last = path["segments"][-1]
    assert (
        skill == "kick"
        and first < math.ceil(s.cfg.tau * _frames("kick"))
        and last == _frames("kick") - 1
    )  # runs on to the end
    assert s.mode == "tracking" and s.snapshot()["commanded_skill"] == "kick"


@pytest.mark.parametrize("planner", PLANNERS)
def test_cross_skill_hops_keep_the_reference_continuous(planner):
    # Mid-dance, kick's prefix is not within A: the planner must hop (with buffers).
    s = make_scheduler(planner=planner, initial_skill="dance")
    c = Clock(s)
    c.run(200)
    s.command("kick")
    jump, yaw_jump, modes = _root_steps(c, 200)
    path = c.of("path_installed")[-1]
    assert path["transitions"] and path["reached"] and path["segments"][0][0] == "dance"
    assert jump.max() < 0.03 and yaw_jump.max() < 0.05
    assert {"transitioning", "buffer"} <= set(modes) and modes[-1] == "tracking"
    assert s.snapshot()["current"]["skill"] == "kick"


def test_noisy_tracking_stays_attached():
    rng = np.random.default_rng(0)
    s = make_scheduler(initial_skill="walk")
    c = Clock(s)
    c.tick()
    for _ in range(200):
        c.tick(noisy(state_of(s.current()), rng, q=0.01, qd=0.05))
        assert s.snapshot()["sim"] < s.cfg.A
    assert s.mode == "tracking" and not c.of("replan") and not c.of("estop")


def test_walk_loops_at_its_end():
    s = make_scheduler(initial_skill="walk")
    c = Clock(s)
    c.run(_frames("walk") - 5 + 20)
    replans = c.of("replan")
    assert [e["trigger"] for e in replans] == ["approaching_end"]
    loop = c.of("path_installed")[-1]
    assert loop["trigger"] == "approaching_end" and loop["segments"][-1][0] == "walk"
    assert s.mode == "tracking" and s.snapshot()["current"]["frame"] < 40


def test_kick_holds_its_last_frame_still():
    s = make_scheduler()
    c = Clock(s)
    c.run(2)
    s.command("kick")
    c.run(_frames("kick") + 30)
    assert c.of("hold") and not c.of("replan")
    ref = s.current()
    cur = s.snapshot()["current"]
    assert (cur["skill"], cur["frame"]) == ("kick", _frames("kick") - 1)
    assert not ref.joint_vel.any() and not ref.body_lin_vel_w.any()
    assert s.mode == "tracking" and s.finished().tolist() == [False]
    s.command("kick")  # commanding the held skill again restarts it
    c.run(2)
    assert c.of("path_installed")[-1]["trigger"] == "command"


def test_same_skill_command_is_ignored_while_running():
    s = make_scheduler(initial_skill="walk")
    c = Clock(s)
    c.run(10)
    s.command("walk")
    c.run(2)
    assert (
        c.of("switch_requested")[-1]["ignored"] and c.of("path_installed")[-1]["trigger"] == "init"
    )


def test_error_between_a_and_b_replans_with_cooldown():
    rng = np.random.default_rng(1)
    s = make_scheduler(initial_skill="walk")
    c = Clock(s)
    c.tick()
    for _ in range(50):  # 1 s with joint-position error 0.25 rad: sim ~ 7.5, A < sim < B
        c.tick(noisy(state_of(s.current()), rng, q=0.25, qd=0.0))
    drift = [e for e in c.of("replan") if e["trigger"] == "drift"]
    assert 1 <= len(drift) <= 2 and not c.of("estop")
    assert all(
        b["t"] - a["t"] >= s.cfg.replan_cooldown_s for a, b in zip(drift, drift[1:], strict=False)
    )


def test_distant_entry_gets_entry_buffers():
    # sim ~ 9 from every frame: A < sim < B, so the entry is planned, placed on the robot
    # and reached through ceil(9 / 10) = 1 buffer step (kappa 1), then tracked. The error is
    # in joint positions: joint velocities count 0.1 in the scheduler's distance.
    rng = np.random.default_rng(2)
    s = make_scheduler()
    state = noisy(frame_state("stand", 0), rng, q=0.3, qd=0.0)
    s.observe(*state, 0.0)
    info = s.snapshot()["path"]["entry"]
    assert s.cfg.A < info["distance"] < s.cfg.B and info["buffers"] == 1
    assert s.mode == "buffer" and s.current().kappa.tolist() == [1]
    s.step()  # the first step after an install with entry buffers is held
    assert s.current().kappa.tolist() == [1]
    s.observe(*state, 0.02)
    s.step()
    assert s.current().kappa.tolist() == [0] and s.mode == "tracking"


def test_planner_switch_and_bad_names():
    s = make_scheduler()
    c = Clock(s)
    c.run(2)
    s.set_planner("nn")
    s.command("dance")
    c.run(2)
    assert c.of("planner_changed") and c.of("path_installed")[-1]["planner"] == "nn"
    assert s.snapshot()["planner"] == "nn"
    with pytest.raises(KeyError):
        s.set_planner("astar")
    with pytest.raises(KeyError):
        s.command("backflip")


def test_snapshot_and_events_are_plain_data():
    s = make_scheduler()
    c = Clock(s)
    c.run(3)
    s.command("dance")
    c.run(3)
    snap = s.snapshot()
    json.dumps(snap)
    json.dumps(c.events)
    assert {"mode", "sim", "A", "B", "path", "plan_latency_ms", "target"} <= set(snap)
    assert snap["path"]["segments"] and all(len(seg) == 3 for seg in snap["path"]["segments"])
    assert all({"t", "type"} <= set(e) for e in c.events)


def test_graph_and_table_of_other_libraries_are_refused(synthetic_clip):
    graph, _, feat = builtin_setup()
    other = FrameTable(MotionLibrary("other", (synthetic_clip,)))
    with pytest.raises(ValueError):
        OnlineScheduler(graph, other, feat)


def test_start_at_is_used_by_the_next_reset_only():
    graph, _, _ = builtin_setup()
    s = make_scheduler()
    c = Clock(s)
    c.run(3)
    s.start_at("kick", 50)
    s.reset(np.zeros(1, np.int64))  # what the env does right after
    assert s.current().frame.tolist() == [graph.frame_node("kick", 50)]
    assert s.mode == "tracking" and s.snapshot()["commanded_skill"] == "kick"
    s.drain_events()
    c.events.clear()
    c.tick()  # robot on the reference: no initialisation replan, it plays on
    assert not c.of("path_installed") and s.snapshot()["current"]["frame"] == 51
    s.reset(np.zeros(1, np.int64))
    assert (
        s.snapshot()["current"]["skill"] == "stand" and s.snapshot()["commanded_skill"] == "stand"
    )
    with pytest.raises((KeyError, IndexError)):
        s.start_at("kick", 10_000)


@pytest.mark.parametrize("planner", PLANNERS)
def test_drift_on_the_commanded_skill_goes_on_with_it(planner):
    """Drifting mid-walk (walk commanded and reached) re-attaches to a walk frame near the
    one tracked (``drift_window_s``); it neither restarts walk from its prefix
    through another skill nor e-stops, although the joint-velocity error alone puts every
    frame beyond B by the paper's plain d."""
    rng = np.random.default_rng(3)
    s = make_scheduler(initial_skill="walk", planner=planner)
    c = Clock(s)
    c.run(150)  # exactly on the reference, past walk's prefix T_cmd (80 frames)
    frame = s.snapshot()["current"]["frame"]
    assert s.mode == "tracking" and frame > 100
    for _ in range(3):  # q error 0.25 rad (sim ~ 7.5 > A), qdot error 1 rad/s (plain d +23)
        c.tick(noisy(state_of(s.current()), rng, q=0.25, qd=1.0))
    drift = [e for e in c.of("path_installed") if e["trigger"] == "drift"]
    assert not c.of("estop") and len(drift) == 1
    path = drift[0]
    assert path["transitions"] == [] and path["segments"][0][0] == "walk"
    assert path["segments"][0][1] > 80 and path["target"].startswith("walk[")
    c.run(5)
    assert s.mode == "tracking"


def _mid_walk(seed: int, **cfg):
    """Return (rng, scheduler, Clock, tracked frame) 150 ticks into walk, on the reference."""
    s = make_scheduler(initial_skill="walk", **cfg)
    c = Clock(s)
    c.run(150)
    return np.random.default_rng(seed), s, c, s.snapshot()["current"]["frame"]


@pytest.mark.parametrize("window", [1.0, None])
def test_drift_replans_stay_near_the_tracked_frame(window):
    """Drifting mid-walk with drift_window_s (default 1 s), the drift replan re-enters walk
    within 1 s of the frame it tracked; with the window off (None, the paper's rule), J's V*
    pulls most such entries a whole step cycle or more ahead (walk 150 -> 412-452)."""
    jumps = []
    for seed in range(1, 6):
        rng, s, c, tracked = _mid_walk(seed, drift_window_s=window)
        for _ in range(3):  # sim ~ 7.5 > A, as in the test above
            c.tick(noisy(state_of(s.current()), rng, q=0.25, qd=1.0))
        drift = [e for e in c.of("path_installed") if e["trigger"] == "drift"]
        assert len(drift) == 1 and not c.of("estop")
        assert drift[0]["entry"]["skill"] == "walk"
        jumps.append(abs(drift[0]["entry"]["frame"] - tracked))
    fps = builtin_setup()[1].library.fps
    if window is None:
        assert sum(j > fps for j in jumps) >= 3
    else:
        assert max(jumps) <= round(window * fps)


@pytest.mark.parametrize("triggers", [("drift",), ("drift", "command")])
def test_command_replans_stay_near_the_tracked_frame_when_windowed(triggers):
    """Commanding kick mid-walk (robot near walk 150): with ``command`` among
    drift_window_triggers the command replan enters walk within 1 s of the tracked frame and
    reaches kick over the graph; without it, J's V* puts the entry straight into kick
    (frames 0-24), a jump of the reference into another skill."""
    fps = builtin_setup()[1].library.fps
    for seed in range(1, 4):
        rng, s, c, tracked = _mid_walk(seed, drift_window_triggers=triggers)
        s.command("kick")
        c.tick(noisy(state_of(s.current()), rng, q=0.05, qd=0.5))
        path = c.of("path_installed")[-1]
        assert path["trigger"] == "command" and path["target"] == cmd_target("kick")
        entry = path["entry"]
        if "command" in triggers:
            assert entry["skill"] == "walk" and abs(entry["frame"] - tracked) <= fps
        else:
            assert entry["skill"] == "kick"


def test_drift_window_must_not_be_negative():
    with pytest.raises(ValueError, match="drift_window_s"):
        make_scheduler(drift_window_s=-0.5)


def test_drift_window_triggers_must_be_replans_with_a_tracked_frame():
    with pytest.raises(ValueError, match="drift_window_triggers.*recovery"):
        make_scheduler(drift_window_triggers=("drift", "recovery"))


def _get_up_lift_off() -> tuple[int, int]:
    """Return get_up's last frame with the seat on the floor and its first 5 cm above it.

    The frames move when get_up is re-authored (shipped: 514 and 550).
    """
    z = builtin_setup()[1].library["get_up"].qpos()[:, 2]
    seated = int(np.flatnonzero(z < 0.15)[-1])
    return seated, seated + int(np.argmax(z[seated:] > z[seated] + 0.05))


def _on_the_rise(**cfg) -> tuple[Clock, tuple[np.ndarray, np.ndarray], int]:
    """Return a Clock 5 ticks into get_up's rise, the state sitting still on its seat, and
    the seat frame."""
    seated, risen = _get_up_lift_off()
    s = make_scheduler(initial_skill="get_up", **cfg)
    s.start_at("get_up", risen)
    s.reset(np.zeros(1, np.int64))
    c = Clock(s)
    c.run(5)  # on the reference
    return c, frame_state("get_up", seated, still=True), seated


def _drift_installs(c: Clock) -> list[dict]:
    return [e for e in c.of("path_installed") if e["trigger"] == "drift"]


def test_a_robot_lagging_its_reference_is_led_on_not_waited_for():
    """Sitting still on get_up's seat while the reference rises ahead: within drift_lag_s
    no drift replan pulls the reference back to the seat (it plays on, as in training); with
    the lag check off (the default), the first drift replan rewinds it behind the frame it
    tracked."""
    frames = {}
    for lag in (2.0, 0.0):
        c, seat, _ = _on_the_rise(drift_lag_s=lag)
        start = c.sched.snapshot()["current"]["frame"]
        c.run(40, seat)  # 0.8 s sitting still
        frames[lag] = (start, c.sched.snapshot()["current"]["frame"], _drift_installs(c))
        assert not c.of("estop")
    start, now, drift = frames[2.0]
    assert not drift and now == start + 40
    start, now, drift = frames[0.0]
    assert drift and now < start


def test_a_robot_stalled_in_one_place_is_led_on():
    """Sitting still on get_up's seat: every drift replan attaches it to the seat again. After
    stall_replans of them (same skill, within stall_frames) the scheduler is stalled and the
    reference leads, as with drift_lag_s = stall_lag_s; with the gate off the drift replans
    go on pulling it back."""
    runs = {}
    for n in (3, 0):
        c, seat, seated = _on_the_rise(stall_replans=n)
        c.run(250, seat)  # 5 s sitting still
        runs[n] = (_drift_installs(c), c.of("stalled"), c.sched.snapshot())
        assert not c.of("estop")
    drift, stalled, snap = runs[3]
    entries = [e["entry"]["frame"] for e in drift]  # the seat's still frames (514-531)
    assert len(entries) == 3 and len(set(entries)) == 1
    assert abs(entries[0] - seated) <= c.sched.cfg.stall_frames
    assert len(stalled) == 1 and stalled[0]["t"] == drift[-1]["t"]
    assert [stalled[0][k] for k in ("skill", "frame", "replans")] == ["get_up", entries[0], 3]
    assert snap["stalled"] and snap["current"]["frame"] > entries[0] + 60  # led on, not back
    drift_off, stalled_off, snap_off = runs[0]
    assert len(drift_off) > len(drift) and not stalled_off and not snap_off["stalled"]
    # pulled back to the seat each time: at most 40 frames past the last drift entry
    assert snap_off["current"]["frame"] < drift_off[-1]["entry"]["frame"] + 40


def test_a_command_ends_a_stall():
    c, seat, _ = _on_the_rise(stall_replans=2)
    c.run(120, seat)
    assert c.sched.stalled
    c.sched.command("stand")
    c.run(1, seat)
    assert not c.sched.stalled and c.of("path_installed")[-1]["trigger"] == "command"


def test_stall_settings_must_not_be_negative():
    with pytest.raises(ValueError, match="stall_replans"):
        make_scheduler(stall_replans=-1)


def test_a_stall_ends_when_the_reference_plays_into_another_skill():
    """Stalled on get_up, the robot follows and the track goes on into the next skill: the
    lag no longer applies there. (The stall is set by hand: in the wild it is the 500 N push
    scenario, get_up's seat on a recovery track that continues into kick.)"""
    c, seat, _ = _on_the_rise(stall_replans=2)
    c.run(120, seat)
    assert c.sched.stalled
    c.run(1)
    assert c.sched.stalled and not c.of("stall_ended")  # still in get_up
    c.sched._stall = (2, ("kick", 0))  # as if stalled in the skill before this one
    c.run(1)
    assert not c.sched.stalled and c.of("stall_ended")[-1]["skill"] == "get_up"


def test_ahead_shows_what_the_installed_track_plays_and_holds_during_an_estop():
    s = make_scheduler()
    c = Clock(s)
    c.run(5)
    s.command("walk")
    c.run(2)  # the command's path is installed at the first observe
    steps = (1, 10, 25)
    seen, now, done, before = [s.ahead(k) for k in steps], s.current(), 0, len(c.events)
    for k, want in zip(steps, seen, strict=True):
        c.run(k - done)  # on the reference all along: no replan
        done = k
        got = s.current()
        np.testing.assert_array_equal(got.frame, want.frame)
        np.testing.assert_allclose(got.root_pos_w, want.root_pos_w, atol=1e-6)
    assert seen[-1].frame[0] != now.frame[0]
    assert "path_installed" not in [e["type"] for e in c.events[before:]]
    s.estop()
    c.run(2)
    assert s.damping
    np.testing.assert_array_equal(s.ahead(25).frame, s.current().frame)
