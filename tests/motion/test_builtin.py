"""Kinematic quality of the built-in skill library (and the metrics and IK behind it)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from switch_app.motion import ik, quality
from switch_app.motion.builtin import SKILL_NAMES, build_builtin_library, builtin_library
from switch_app.motion.manifest import load_library
from switch_app.robot import g1

FPS = 50.0
MIN_DURATION, MAX_DURATION = 3.0, 16.0  # s (walk, dance: ZMP-timed shifts; get_up: 1.5 s still)
MAX_SLIDE = 0.02  # m, stance-foot drift while in contact
MAX_PENETRATION = 0.01  # m, any robot geom below the floor
MAX_FLOOR_GAP = 0.02  # m, the lowest robot geom above the floor (something always touches)
MAX_JOINT_ACCEL = 50.0  # rad/s^2, second finite difference at 50 fps
COM_SLACK = 0.01  # m, the support hull is grown by this much
MIN_GROUND_MARGIN = 0.04  # m, COM and ZMP inside the feet while they alone carry a ground skill
MIN_ZMP_MARGIN = 0.01  # m, ZMP (inverse dynamics) inside the standing feet's support
POSE_TOL = 0.02  # rad (or m): first/last frames vs the default standing pose
LYING_TOL = 0.05  # rad (or m): lie_down's last frame vs get_up's first
STANDING = ("stand", "walk", "kick", "kungfu", "dance")


@pytest.fixture(scope="module")
def library():
    return builtin_library()  # the process's shared build (read-only)


@pytest.fixture(scope="module")
def geometry(library):
    model = g1.load_model(copy=False)
    return {c.name: quality.clip_geometry(c, model) for c in library.clips}


def test_skills_in_order(library):
    assert library.skill_names == SKILL_NAMES
    assert library.skill_names == (
        "stand",
        "walk",
        "kick",
        "kungfu",
        "dance",
        "lie_down",
        "get_up",
    )


@pytest.mark.parametrize("name", SKILL_NAMES)
def test_duration_and_rate(library, name):
    clip = library[name]
    clip.validate(name)
    assert clip.fps == FPS
    assert MIN_DURATION <= clip.duration <= MAX_DURATION


@pytest.mark.parametrize("name", SKILL_NAMES)
def test_stance_feet_do_not_slide(library, geometry, name):
    g = geometry[name]
    # Both the clip's own labels and a stricter geometric one (lowest foot point < 1 cm).
    assert quality.max_foot_slide(g.foot_xy, library[name].contact) < MAX_SLIDE
    touching = g.foot_lowest_z < quality.CONTACT_HEIGHT
    assert quality.max_foot_slide(g.foot_xy, touching) < MAX_SLIDE


@pytest.mark.parametrize("name", SKILL_NAMES)
def test_nothing_sinks_into_the_floor(geometry, name):
    g = geometry[name]
    assert g.foot_lowest_z.min() > -MAX_PENETRATION
    assert g.lowest_z.min() > -MAX_PENETRATION


@pytest.mark.parametrize("name", SKILL_NAMES)
def test_body_rests_on_the_floor_every_frame(geometry, name):
    """No frame floats: the clips have no flight phase, so some geom always touches."""
    assert geometry[name].lowest_z.max() < MAX_FLOOR_GAP


@pytest.mark.parametrize("name", SKILL_NAMES)
def test_joint_limits_hold(library, name):
    assert quality.joint_limit_excess(library[name].joint_pos, g1.load_model(copy=False)) < 1e-9


@pytest.mark.parametrize("name", SKILL_NAMES)
def test_joint_accelerations_are_bounded(library, name):
    clip = library[name]
    assert quality.max_joint_accel(clip.joint_pos, clip.fps) < MAX_JOINT_ACCEL


@pytest.mark.parametrize("name", SKILL_NAMES)
def test_com_over_support_when_static(library, geometry, name):
    margins = quality.com_margins(geometry[name], library[name].fps)
    static = ~np.isnan(margins)
    assert static.sum() >= 25  # every skill has standing pauses (0.5 s or more)
    assert margins[static].min() > -COM_SLACK


@pytest.mark.parametrize("name", SKILL_NAMES)
def test_com_stays_near_the_support_while_standing(library, geometry, name):
    """Standing skills are quasi-static; the ground skills land and lift the seat in a crouch
    with the COM well over the feet (it was 5 cm behind the heels, and get_up tipped back)."""
    margins = quality.com_margins(geometry[name], library[name].fps, max_speed=np.inf)
    worst = np.nanmin(margins)
    assert worst > (-COM_SLACK if name in STANDING else MIN_GROUND_MARGIN)


@pytest.mark.parametrize("name", STANDING)
def test_weight_shifts_keep_the_zmp_over_the_feet(library, geometry, name):
    """The feet can produce every standing skill's motion (the ZMP of its inverse dynamics).

    Before the shifts were timed from their length, walk asked for a ZMP 17 cm outside the
    support and the robot tipped over the stance foot's edge at the end of each shift.
    """
    margins = quality.zmp_margins(geometry[name], library[name].fps)
    assert np.nanmin(margins) > MIN_ZMP_MARGIN


@pytest.mark.parametrize("name", ("lie_down", "get_up"))
def test_seat_lands_and_lifts_with_the_zmp_over_the_feet(library, geometry, name):
    """In every frame where the feet alone carry a ground skill, the ZMP is inside them.

    Sitting 18 cm behind the ankles, the seat lifted with the ZMP 6 cm behind the heels:
    no controller can do that without tipping back onto the seat.
    """
    margins = quality.zmp_margins(geometry[name], library[name].fps)
    assert np.nanmin(margins) > MIN_GROUND_MARGIN


MIN_SEATED_MARGIN = -0.015
"""m: whole-body COM inside everything touching, the hull grown 1.5 cm. get_up's second
knee-up at lie_down's upright pitch (``builtin.GET_UP_SIT``) reads -1.2 cm, over the hull's
front edge, and tips back in physics less often than the old pose at -0.6 cm (v73 was
e-stopped from 0 of 41 get_up starts against 12); the knees-bent sit-up this guards against
read -4.8 cm."""


@pytest.mark.parametrize("name", ("lie_down", "get_up"))
def test_sitting_with_the_back_up_is_statically_supported(library, name):
    """While the back is off the floor and the seat (or hands) touches, the whole-body COM is
    over the hull of every touching geom: seat, feet and hands.

    get_up sat up with the knees bent: the legs (15 N m about the hips) could not hold down
    against the upper body (41 N m), and in physics the feet rose instead of the torso
    (-4.8 cm here; lie_down lay back the same way).
    """
    margins = quality.seated_support_margins(library[name].qpos(), g1.load_model(copy=False))
    assert (~np.isnan(margins)).sum() >= 25
    assert np.nanmin(margins) > MIN_SEATED_MARGIN


def test_seated_support_margin_sees_the_sit_pose():
    """The sitting pose itself (feet planted, seat down) is supported; lying is not counted."""
    lie = builtin_library()["lie_down"].qpos()
    margins = quality.seated_support_margins(lie, g1.load_model(copy=False))
    assert np.isnan(margins[-1])  # lying: the back is on the floor
    assert np.nanmax(margins) > 0.05  # sitting, knees up, feet flat: well inside


def test_zmp_of_a_translating_rigid_body_leads_its_com_by_the_pendulum_term():
    """Still: the ZMP is the COM's projection. Sliding rigidly with horizontal acceleration
    a (no rotation, so no change of angular momentum): it is c - c_z a / g, exactly."""
    model = g1.load_model(copy=False)
    t = np.arange(20) / 50.0
    qpos = np.tile(g1.default_qpos(), (len(t), 1))
    still = quality.zmp_inverse_dynamics(qpos, 50.0, model)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos[0]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    com = data.subtree_com[0].copy()
    np.testing.assert_allclose(still, np.tile(com[:2], (len(t), 1)), atol=1e-9)
    a = 2.0
    qpos[:, 0] += 0.5 * a * t**2
    moving = quality.zmp_inverse_dynamics(qpos, 50.0, model)
    g = -model.opt.gravity[2]
    lead = moving[2:-2, 0] - (com[0] + 0.5 * a * t[2:-2] ** 2)
    np.testing.assert_allclose(lead, -com[2] * a / g, atol=1e-6)
    np.testing.assert_allclose(moving[2:-2, 1], com[1], atol=1e-9)


@pytest.mark.parametrize("name", STANDING)
def test_standing_skills_start_and_end_at_default_pose(library, name):
    qpos, ref = library[name].qpos(), g1.default_qpos()
    assert quality.pose_distance(qpos[0], ref) < POSE_TOL
    assert quality.pose_distance(qpos[-1], ref) < POSE_TOL


def test_lie_down_and_get_up_connect_standing_to_lying(library, geometry):
    ref = g1.default_qpos()
    lie, up = library["lie_down"].qpos(), library["get_up"].qpos()
    assert quality.pose_distance(lie[0], ref) < POSE_TOL
    assert quality.pose_distance(up[-1], ref) < POSE_TOL
    # lie_down lies 5 cm further back than get_up's first frame, the lying pose of a lie_down
    # that sits at SIT_* (builtin.get_up).
    assert quality.pose_distance(up[0], lie[-1]) < LYING_TOL
    # Lying: the back and the heels on the floor, the pelvis low and nearly horizontal.
    for g, t in ((geometry["lie_down"], -1), (geometry["get_up"], 0)):
        assert abs(g.nonfoot_lowest_z[t]) < 0.01
        assert g.foot_lowest_z[t].max() < 0.01
    assert lie[-1, 2] < 0.25
    assert quality.pose_distance(lie[-1], ref) > 1.2  # tilted by more than 1.2 rad


def test_build_is_deterministic(library):
    assert build_builtin_library().content_hash() == library.content_hash()


def test_the_shared_library_is_read_only(library):
    assert load_library("builtin") is library
    with pytest.raises(ValueError, match="read-only"):
        library["walk"].joint_pos[0, 0] = 1.0


# -- the metrics behind the tests ---------------------------------------------------------


def test_foot_slide_measures_drift_within_each_contact_phase():
    xy = np.zeros((6, 2, 2))
    xy[:, 0, 0] = [0.0, 0.01, 0.03, 0.5, 0.5, 0.51]  # left foot: drift 3 cm, lift, 1 cm
    contact = np.ones((6, 2), bool)
    contact[3, 0] = False  # the jump to 0.5 happens in the air
    assert quality.max_foot_slide(xy, contact) == pytest.approx(0.03)


def test_support_margin_of_unit_square():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert quality.support_margin(np.array([0.5, 0.5]), square) == pytest.approx(0.5)
    assert quality.support_margin(np.array([0.9, 0.5]), square, 0.1) == pytest.approx(0.2)
    assert quality.support_margin(np.array([1.2, 0.5]), square) == pytest.approx(-0.2)


def test_joint_accel_of_a_parabola():
    t = np.arange(10) / FPS
    q = np.tile(0.5 * 3.0 * t[:, None] ** 2, (1, 29))  # q = a t^2 / 2 with a = 3 rad/s^2
    assert quality.max_joint_accel(q, FPS) == pytest.approx(3.0)


def test_pose_distance_ignores_horizontal_offset_and_sees_tilt():
    ref = g1.default_qpos()
    moved = ref.copy()
    moved[:2] += [0.45, -0.2]
    assert quality.pose_distance(moved, ref) == pytest.approx(0.0)
    tilted = ref.copy()
    tilted[3:7] = [np.cos(0.05), 0.0, np.sin(0.05), 0.0]  # 0.1 rad about y
    assert quality.pose_distance(tilted, ref) == pytest.approx(0.1)


# -- the IK --------------------------------------------------------------------------------


def _foot_task(pos_w: np.ndarray) -> ik.FrameTask:
    return ik.FrameTask("left_ankle_roll_link", pos_w=pos_w, pos_weight=100.0)


def test_ik_reaches_a_reachable_foot_target():
    model = g1.load_model(copy=False)
    data = mujoco.MjData(model)
    q0 = g1.default_qpos()
    target = np.array([0.1, 0.12, 0.15])  # foot lifted 11 cm and forward
    q = ik.solve_ik(model, data, q0, [_foot_task(target)], posture=q0[7:], posture_weight=1e-3)
    np.testing.assert_allclose(data.xpos[model.body("left_ankle_roll_link").id], target, atol=1e-4)
    assert quality.joint_limit_excess(q[None, 7:], model) < 1e-12


def test_ik_stays_within_joint_limits_for_an_unreachable_target():
    model = g1.load_model(copy=False)
    data = mujoco.MjData(model)
    free = np.zeros(model.nv, bool)
    free[6:12] = True  # the left leg only: the pelvis cannot follow
    q = ik.solve_ik(
        model, data, g1.default_qpos(), [_foot_task(np.array([1.5, 0.1, 0.0]))], free_dofs=free
    )
    assert quality.joint_limit_excess(q[None, 7:], model) < 1e-12
    np.testing.assert_array_equal(q[:7], g1.default_qpos()[:7])


def test_clearance_task_lifts_a_geom_out_of_the_floor():
    model = g1.load_model(copy=False)
    data = mujoco.MjData(model)
    q0 = g1.default_qpos()
    q0[2] -= 0.05  # feet 5 cm into the floor
    feet = tuple(int(i) for i in range(model.ngeom) if "foot" in (model.geom(i).name or ""))
    q = ik.solve_ik(
        model, data, q0, [ik.ClearanceTask(feet, weight=100.0)], posture=q0[7:], posture_weight=1.0
    )
    assert ik.lowest_points(model, data, np.array(feet))[:, 2].min() > -1e-4
    assert q[2] > q0[2]


def test_hull_margin_of_a_line_support_is_the_distance_to_the_segment():
    """A collinear support (one heel and the seat in a line) has no area: Qhull refuses it."""
    line = np.array([[0.0, 0.0], [1.0, -1.0], [2.0, -2.0]])  # a diagonal segment
    assert quality._hull_margin(np.array([1.0, -1.0]), line) == pytest.approx(0.0, abs=1e-9)
    assert quality._hull_margin(np.array([1.0, 0.0]), line) == pytest.approx(-np.sqrt(0.5))
    assert quality._hull_margin(np.array([3.0, -3.0]), line) == pytest.approx(-np.sqrt(2.0))


DESCENT_Z = (0.25, 0.65)
"""Root heights (m) between standing and the crouch, where lie_down must not rest."""


def _lie_down_descent_vz(clip) -> np.ndarray:
    """Root vertical velocity (m/s) of lie_down's frames up to the crouch within DESCENT_Z."""
    z = clip.root_pos_w[:, 2]
    first_low = int(np.argmax(z < DESCENT_Z[0]))
    vz = np.gradient(z) * clip.fps
    sel = (z > DESCENT_Z[0]) & (z < DESCENT_Z[1]) & (np.arange(len(z)) < first_low)
    return vz[sel]


def test_the_via_squat_lie_down_passes_the_squat_in_motion_leaning_forward():
    """Without the hold, the squat (0.40 m) is passed sinking, never held: a robot started
    there cannot hold it (session 11). The COM stays ahead of the ankles while it does
    (leaning back, the robot tipped over)."""
    from switch_app.motion.builtin import lie_down

    clip = lie_down(hold_squat=False)
    vz = _lie_down_descent_vz(clip)
    assert len(vz) > 50 and vz.max() < -0.1, vz.max()
    model = g1.load_model(copy=False)
    data = mujoco.MjData(model)
    ankles = [model.body(f"{s}_ankle_roll_link").id for s in ("left", "right")]
    z, qpos = clip.root_pos_w[:, 2], clip.qpos()
    for f in np.flatnonzero((z > 0.35) & (np.arange(len(z)) < int(np.argmax(z < 0.35)))):
        data.qpos[:] = qpos[f]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        ahead = data.subtree_com[1, 0] - data.xpos[ankles, 0].mean()
        assert ahead > 0.02, (f, ahead)
    # Down to 0.25 m the hips stay off their flexion limit (-2.53 rad; a via key that let
    # the pelvis sink fast while still leaning forward reached it).
    hips = [model.joint(f"{s}_hip_pitch_joint").qposadr[0] - 7 for s in ("left", "right")]
    descent = clip.joint_pos[: int(np.argmax(z < DESCENT_Z[0])), hips]
    assert descent.min() > model.jnt_range[hips[0] + 1, 0] + 0.1, descent.min()


def test_the_held_squat_fails_the_in_motion_check(library):
    """The check can fail: the shipped lie_down holds the squat (LIE_DOWN_HOLDS_SQUAT)."""
    assert _lie_down_descent_vz(library["lie_down"]).max() > -0.02


def _lift_off(clip) -> tuple[float, float]:
    """Return get_up's COM behind the feet's balance point where its seat lifts off, m, and
    the peak rise speed of its pelvis from there to the squat, m/s."""
    from switch_app.motion.builtin import FOOT_CENTRE, SQUAT_HEIGHT

    z = clip.root_pos_w[:, 2]
    up = int(np.argmax(z > 0.25))  # rising: lying and sitting, the pelvis is below 0.16 m
    vz = np.gradient(z) * clip.fps
    lift = int(np.flatnonzero(vz[:up] < 0.01)[-1])  # the seat's last still frame
    model = g1.load_model(copy=False)
    data = mujoco.MjData(model)
    data.qpos[:] = clip.qpos()[lift]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    ankles = [model.body(f"{s}_ankle_roll_link").id for s in ("left", "right")]
    back = data.xpos[ankles, 0].mean() + FOOT_CENTRE[0] - data.subtree_com[1, 0]
    rise = np.diff(z[lift : lift + int(np.argmax(z[lift:] > SQUAT_HEIGHT - 0.01))]) * clip.fps
    return float(back), float(rise.max())


def test_get_up_leans_further_forward_and_rises_slower_when_asked(library, monkeypatch):
    """RISE_COM_BACK and RISE_TIME reshape only get_up's lift-off (session 17's variant);
    the shipped values keep lie_down's crouch, 5 cm behind the balance point."""
    import switch_app.motion.builtin as builtin

    back, speed = _lift_off(library["get_up"])
    assert 0.04 < back < 0.06 and speed > 0.14, (back, speed)
    monkeypatch.setattr(builtin, "RISE_COM_BACK", 0.02)
    monkeypatch.setattr(builtin, "RISE_TIME", 4.0)
    back, speed = _lift_off(builtin.get_up(library["lie_down"]))
    assert 0.01 < back < 0.03 and speed < 0.13, (back, speed)
