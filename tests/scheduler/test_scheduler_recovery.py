"""E-stop and safety recovery on the built-in graph (Problem B), both planners."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scheduler_helpers import (
    Clock,
    builtin_setup,
    cmd_target,
    frame_state,
    last_frame,
    make_scheduler,
)
from scipy.spatial.transform import Rotation

from switch_app.graph.planners import target_prefix
from switch_app.motion.kinematics import gravity_b, tilt_gap, wxyz_to_xyzw, xyzw_to_wxyz
from switch_app.reference.frame import quat_rotate
from switch_app.scheduler import SchedulerCfg

PLANNERS = ["graph", "nn"]
LYING = ("lie_down", last_frame("lie_down"))


def _fallen(planner: str, skill: str = "walk"):
    """Walk for a while, then the robot lies still (a fall): returns the clock and the state."""
    s = make_scheduler(planner=planner)
    c = Clock(s)
    c.run(2)
    s.command(skill)
    c.run(40)
    c.events.clear()
    return c, frame_state(*LYING, yaw=0.5, xy=(1.0, 2.0), still=True)


def _run_until(clock: Clock, kind: str, limit: int, state=None) -> int:
    for i in range(limit):
        clock.tick(state)
        if clock.of(kind):
            return i
    raise AssertionError(f"no '{kind}' event within {limit} ticks: {clock.types()}")


@pytest.mark.parametrize("planner", PLANNERS)
def test_divergence_estops_after_diverge_ticks(planner):
    c, lying = _fallen(planner)
    s = c.sched
    c.run(2, lying)
    assert not s.damping  # 2 checks with sim >= B: not yet
    c.tick(lying)
    (ev,) = c.of("estop")
    assert ev["reason"] == "tracking_diverged" and ev["sim"] >= s.cfg.B
    assert s.damping and s.mode == "estop"
    frame = s.snapshot()["current"]["frame"]
    c.run(5, lying)  # the reference is held during the e-stop
    assert s.snapshot()["current"]["frame"] == frame


@pytest.mark.parametrize("planner", PLANNERS)
def test_recovery_waits_for_stationarity(planner):
    c, (qpos, qvel) = _fallen(planner)
    s = c.sched
    rolling = qvel.copy()
    rolling[3:6] = [0.0, 1.0, 0.0]  # still turning at 1 rad/s
    c.run(150, (qpos, rolling))  # 3 s
    assert s.mode == "estop" and not c.of("recovery_started")
    t_still = c.t
    i = _run_until(c, "recovery_started", 100, (qpos, qvel))
    assert i * c.dt >= s.cfg.stationary_hold_s - 1e-9
    assert c.of("recovery_started")[0]["t"] - t_still >= s.cfg.stationary_hold_s - 1e-9
    assert s.mode == "recovering" and not s.damping


def test_graph_recovery_routes_through_get_up():
    c, lying = _fallen("graph")
    s = c.sched
    _run_until(c, "recovery_started", 200, lying)
    path = c.of("path_installed")[-1]
    assert path["trigger"] == "recovery" and path["target"] == cmd_target("walk")
    skills = [seg[0] for seg in path["segments"]]
    assert skills[0] in ("lie_down", "get_up") and "get_up" in skills and skills[-1] == "walk"
    # The robot now follows the reference: recovered once it reaches walk's prefix.
    _run_until(c, "recovered", 1500)
    assert s.mode == "tracking" and s.snapshot()["current"]["skill"] == "walk"


def test_nn_recovery_is_two_stage_through_get_up():
    c, lying = _fallen("nn")
    s = c.sched
    _run_until(c, "recovery_started", 200, lying)
    assert c.of("two_stage")
    # T_rec is get_up's prefix (its length follows the clip's, re-authored now and then).
    rec = target_prefix(builtin_setup()[0], "get_up", s.cfg.tau).key
    assert rec.startswith("get_up[0:")
    first = c.of("path_installed")[-1]
    assert first["target"] == rec and s.mode == "recovering"
    _run_until(c, "recovered", 1500)
    assert c.of("stage_reached")[0]["target"] == rec
    assert s.snapshot()["stage_target"] is None
    installs = c.of("path_installed")
    assert [e["trigger"] for e in installs][1] == "recovery_stage2"
    assert installs[1]["target"] == cmd_target("walk") and installs[1]["segments"][0][0] == "get_up"
    assert s.mode == "tracking" and s.snapshot()["current"]["skill"] == "walk"


@pytest.mark.parametrize("planner", PLANNERS)
def test_standing_robot_under_a_lying_reference(planner):
    s = make_scheduler(planner=planner)
    c = Clock(s)
    c.run(2)
    s.command("lie_down")
    c.run(last_frame("lie_down") + 5)  # to lie_down's held last frame
    c.events.clear()
    standing = frame_state("stand", 0, still=True)
    _run_until(c, "recovery_started", 200, standing)
    assert c.of("estop")[0]["reason"] == "tracking_diverged"
    path = c.of("path_installed")[-1]
    prefix = target_prefix(builtin_setup()[0], "lie_down", s.cfg.tau).key
    assert path["target"] == prefix and path["segments"][-1][0] == "lie_down"
    assert path["entry"]["distance"] < s.cfg.A  # a standing entry, not a lying one


def test_user_estop_damps_at_once_and_waits_for_release():
    s = make_scheduler()
    c = Clock(s)
    c.run(5)
    s.estop()
    assert s.damping  # before the next observe
    still = frame_state("stand", 0, still=True)
    c.run(200, still)
    assert c.of("estop")[0]["reason"] == "user" and s.mode == "estop"
    assert not c.of("recovery_started")
    s.command("kick")  # retargets the recovery without releasing the e-stop
    c.run(5, still)
    assert c.of("switch_requested")[-1]["deferred"] and s.mode == "estop"
    s.release()
    _run_until(c, "recovery_started", 100, still)
    assert c.of("path_installed")[-1]["target"] == cmd_target("kick")


def test_no_entry_at_init_estops():
    s = make_scheduler()
    qpos, qvel = frame_state("stand", 0)
    qvel[6:] = 8.0  # every joint at 8 rad/s: >= 23 from every frame (velocity weight 0.1)
    Clock(s).tick((qpos, qvel))
    assert s.mode == "estop" and s.snapshot()["estop"]["reason"] == "no_entry"


def test_recovery_is_deferred_while_no_frame_is_close_enough():
    c, (qpos, qvel) = _fallen("graph")
    s = c.sched
    qpos[7:] += 1.2  # a pose > recovery_max_entry from every lying frame
    c.run(150, (qpos, qvel))
    deferred = c.of("recovery_deferred")
    assert len(deferred) >= 2 and deferred[0]["nearest"] > s.cfg.recovery_max_entry
    assert deferred[1]["t"] - deferred[0]["t"] >= s.cfg.replan_cooldown_s - 1e-9
    assert s.mode == "estop" and not c.of("recovery_started")


def _long_axis(quat_wxyz) -> np.ndarray:
    """Unit horizontal direction of the pelvis z axis (head to feet reversed) of a lying body."""
    z = quat_rotate(np.asarray(quat_wxyz, np.float64), np.array([0.0, 0.0, 1.0]))
    return z[:2] / np.linalg.norm(z[:2])


@pytest.mark.parametrize("roll", [0.5 * np.pi, -0.5 * np.pi, np.pi])
def test_recovery_lays_the_reference_along_a_robot_on_its_side_or_front(roll):
    """On its side or front, a robot's heading is where it faced, not its long axis; the
    recovery entry turns the reference onto the long axis (SchedulerCfg.recovery_headings)."""
    angles = {}
    for headings in [(0.0,), SchedulerCfg().recovery_headings]:
        c, (qpos, qvel) = _fallen("graph")
        q = Rotation.from_quat(wxyz_to_xyzw(qpos[3:7])) * Rotation.from_rotvec([0, 0, roll])
        qpos[3:7] = xyzw_to_wxyz(q.as_quat())  # rolled about the long axis, same spot
        c.sched.cfg = dataclasses.replace(c.sched.cfg, recovery_headings=headings)
        _run_until(c, "recovery_started", 200, (qpos, qvel))
        ref = c.sched.current().root_quat_w[0]
        cos = float(_long_axis(ref) @ _long_axis(qpos[3:7]))
        angles[len(headings)] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    assert angles[1] > 60.0  # the plain heading: the reference lies across the robot
    assert angles[4] < 10.0


@pytest.mark.parametrize("motions", ["builtin", "builtin-roll"])
def test_a_robot_face_down_rolls_over_where_the_library_can(motions):
    """Face down, the recovery enters roll_over on ``builtin-roll`` (and plans on through
    get_up); on ``builtin`` it has only get_up, lying on its back, to enter."""
    s = make_scheduler(motions)
    c = Clock(s)
    c.run(2)
    s.command("walk")
    c.run(40)
    qpos, qvel = frame_state(*LYING, yaw=0.5, xy=(1.0, 2.0), still=True)
    q = Rotation.from_quat(wxyz_to_xyzw(qpos[3:7])) * Rotation.from_rotvec([0, 0, np.pi])
    qpos[3:7] = xyzw_to_wxyz(q.as_quat())  # turned over about the long axis: face down
    _run_until(c, "recovery_started", 200, (qpos, qvel))
    entered = s.snapshot()["current"]["skill"]
    ref = np.asarray(s.current().root_quat_w[0], np.float64)
    tilt = float(tilt_gap(gravity_b(ref), gravity_b(qpos[3:7])))
    if motions == "builtin":  # the reference lies on its back, the robot on its front
        assert entered != "roll_over" and tilt > 1.5
        return
    assert entered == "roll_over" and tilt < SchedulerCfg().max_entry_tilt_gap
    skills = [seg[0] for seg in s.snapshot()["path"]["segments"]]
    assert skills.index("get_up") > skills.index("roll_over")


def _tilt_deg(quat_wxyz) -> float:
    """Angle between the pelvis z axis and the world's vertical, deg."""
    z = quat_rotate(np.asarray(quat_wxyz, np.float64), np.array([0.0, 0.0, 1.0]))
    return float(np.degrees(np.arccos(np.clip(z[2], -1.0, 1.0))))


def _tipped_back_from_sitting():
    """A robot that fell back from sitting: lie_down's seated joints, pelvis tilted ~105 deg."""
    clip = builtin_setup()[1].library["lie_down"]
    lifts = np.flatnonzero((clip.contact.sum(axis=1) == 1) & (clip.root_pos_w[:, 2] < 0.2))
    qpos, qvel = frame_state("lie_down", int(lifts[0]) - 5, still=True)  # before a leg lifts
    q = Rotation.from_rotvec([0.0, -np.radians(80.0), 0.0]) * Rotation.from_quat(
        wxyz_to_xyzw(qpos[3:7])
    )
    qpos[3:7], qpos[2] = xyzw_to_wxyz(q.as_quat()), 0.1
    assert _tilt_deg(qpos[3:7]) > 95.0
    return qpos, qvel


@pytest.mark.parametrize("gate", [SchedulerCfg().max_entry_tilt_gap, None])
def test_recovery_of_a_robot_tipped_back_enters_a_lying_frame(gate):
    """d sees the bent legs and picks a seated frame; the tilt gate keeps the entry lying.

    Measured with the shipped policy (session 9): put on a seated reference, a robot lying
    like this could not follow it and was e-stopped again, 5-15 times in a level trial.
    """
    graph, table, _ = builtin_setup()
    s = make_scheduler(max_entry_tilt_gap=gate)
    c = Clock(s)
    c.run(2)
    s.command("walk")
    c.run(40)
    _run_until(c, "recovery_started", 300, _tipped_back_from_sitting())
    entry = c.of("path_installed")[-1]["entry"]
    node = graph.frame_node(entry["skill"], entry["frame"])
    tilt = _tilt_deg(table.root_quat_w[node])
    if gate is None:
        assert tilt < 45.0, entry  # the seated frame d prefers: what the gate is for
    else:
        assert tilt > 60.0, entry
        assert entry["distance"] < s.cfg.recovery_max_entry


@pytest.mark.parametrize("rewind", [0.0, 0.05])
def test_recovery_can_enter_a_still_stretch_at_its_start(rewind):
    """A robot lying face down and damped matches roll_over's 1.5 s hold, all of whose frames
    are near-identical; the planner takes the last (shortest path), ``recovery_rewind_still``
    its first, so the robot gets the hold."""
    s = make_scheduler("builtin-roll", recovery_rewind_still=rewind)
    clip = builtin_setup("builtin-roll")[1].library["roll_over"]
    hold = np.flatnonzero(np.abs(clip.joint_pos - clip.joint_pos[100]).max(axis=1) < 0.05)
    c = Clock(s)
    c.run(2)
    qpos, qvel = frame_state("roll_over", 100, 0.5, (1.0, 2.0), True, "builtin-roll")
    qpos[7:] += 0.02  # a damped robot lies near, not on, the reference
    _run_until(c, "recovery_started", 300, (qpos, qvel))
    entered = s.snapshot()["current"]
    assert entered["skill"] == "roll_over"
    if rewind == 0.0:
        assert entered["frame"] > hold[0] + 25  # late in the hold: half of it is gone
    else:
        assert entered["frame"] <= hold[0] + 3  # the hold's start (the cursor may have moved)


@pytest.mark.parametrize("gate", [None, 0.3])
def test_recovery_can_be_kept_to_frames_at_rest(gate):
    """A robot at rest in roll_over's prop pose: without the gate the recovery enters the prop,
    a reference already under way; with ``recovery_still_joint_vel`` a frame at rest."""
    s = make_scheduler("builtin-roll", recovery_still_joint_vel=gate)
    clip = builtin_setup("builtin-roll")[1].library["roll_over"]
    speed = np.abs(clip.joint_vel).max(axis=1)
    c = Clock(s)
    c.run(2)
    qpos, qvel = frame_state("roll_over", 190, 0.5, (1.0, 2.0), True, "builtin-roll")
    _run_until(c, "recovery_started", 300, (qpos, qvel))
    path = s.snapshot()["path"]["segments"][0]
    entry = path[1]
    if gate is None:
        assert abs(entry - 190) < 20 and speed[entry - 12 : entry + 13].max() > 0.3
    else:
        assert speed[max(entry - 12, 0) : entry + 13].max() < gate


def test_the_still_gate_judges_each_clip_by_its_own_frames():
    """A frame is at rest when every frame of its clip within 12 of it is slow; the window
    stops at the clip's ends. get_up's last frames lie still, roll_over's first ones move
    (its arms come down): a window running on across that boundary marked get_up's end as
    moving, and so kept recoveries from entering it."""
    s = make_scheduler("builtin-roll", recovery_still_joint_vel=0.3)
    table = builtin_setup("builtin-roll")[1]
    slow = np.abs(table.joint_vel).max(axis=1) < 0.3
    for a, n in zip(table.skill_start, table.skill_len, strict=True):
        want = [slow[a + max(i - 12, 0) : a + min(i + 13, n)].all() for i in range(n)]
        assert s.planning.still[a : a + n].tolist() == want
    get_up_end = table.skill_start[6] + table.skill_len[6] - 1
    assert s.planning.still[get_up_end] and not slow[get_up_end + 1 : get_up_end + 13].all()


@pytest.mark.parametrize("settle", [25, 75])
def test_a_recovery_entry_gap_is_allowed_for_recovery_settle_steps(settle):
    """The entry gap raises A and B by its d, decaying to 0 over ``recovery_settle_steps``."""
    c = Clock(make_scheduler(recovery_settle_steps=settle))
    c.run(2)
    qpos, qvel = frame_state(*LYING, yaw=0.5, xy=(1.0, 2.0), still=True)
    qpos[7:] += 0.3  # a gap to close (d about 11)
    _run_until(c, "recovery_started", 200, (qpos, qvel))
    allowance = np.asarray(c.sched.player.track.allowance)
    raised = np.flatnonzero(allowance > 0)
    assert allowance[0] > 0 and raised[-1] - raised[0] + 1 >= settle - 1
    assert raised[-1] < settle + 40  # then the plain thresholds again


@pytest.mark.parametrize(
    ("recovery_b", "skills", "stops"),
    [(None, (), True), (30.0, (), False), (30.0, ("roll_over",), False), (30.0, ("get_up",), True)],
)
def test_recovery_b_keeps_a_recovering_robot_that_strays(recovery_b, skills, stops):
    """While recovering in ``recovery_B_skills``, the divergence e-stop waits for
    ``recovery_B`` instead of B: a robot 19 d units off roll_over is stopped only with B."""
    c = Clock(make_scheduler("builtin-roll", recovery_B=recovery_b, recovery_B_skills=skills))
    c.run(2)
    qpos, qvel = frame_state("roll_over", 60, 0.5, (1.0, 2.0), True, "builtin-roll")
    _run_until(c, "recovery_started", 200, (qpos, qvel))
    c.events.clear()
    qpos = qpos.copy()
    qpos[7:] += 0.5  # sim ~19: above B (14), below 30
    c.run(10, (qpos, qvel))
    diverged = [e for e in c.of("estop") if e["reason"] == "tracking_diverged"]
    assert bool(diverged) == stops, c.types()


def test_an_unknown_recovery_b_skill_is_named_in_the_error():
    """A misspelt skill would leave recovery_B off without a word: it is refused instead."""
    with pytest.raises(ValueError, match=r"recovery_B_skills: unknown skills \['rol_over'\]"):
        make_scheduler("builtin-roll", recovery_B=24.0, recovery_B_skills=("rol_over",))


def test_an_unknown_initial_skill_is_named_in_the_error():
    with pytest.raises(ValueError, match=r"scheduler.initial_skill: no skill 'sstand'; have \["):
        make_scheduler(initial_skill="sstand")
