"""The built-in skill library, authored as keyframes + IK in code (layer: motion).

Seven skills for the G1 at 50 fps, in this order: stand, walk, kick, kungfu, dance, lie_down,
get_up. They are what a fresh clone trains and runs on, so they are built to be easy to
track: slow, quasi-static (the COM is moved over the stance foot before the other foot
lifts), feet placed flat and never sliding (see ``keyframes`` for the IK channels). stand,
walk, kick, kungfu and dance start and end in ``g1.default_qpos()`` (walk ends 0.45 m
further forward); lie_down starts there and ends lying on the back, legs straight; get_up
starts from lie_down's last frame and ends standing. The two ground skills land and lift
the seat in a crouch (knees fully bent, torso and arms forward) with the COM over the feet,
so the feet alone carry the body only while they can (COM and ZMP about
5 cm inside the heel edge); the seat carries the leaning back and sitting up. The back
goes down and comes up with the legs straight (their weight holds the seat down against
the upper body's; with the knees up it cannot), and the knees bend or stretch one leg at
a time, the other heel and the seat carrying the body. ``foot
contact`` labels are geometric (lowest foot point within 1.5 cm of the floor). Building is
deterministic (~15 s); ``builtin_library`` keeps the result in memory and on disk
(``library_cache``: keyed by the source that authors it, rebuilt when that changes).

``builtin-roll`` is the same seven and an eighth, ``roll_over``: from lying face down onto
get_up's first frame, recorded from the G1 under PD in MuJoCo (``motion.roll_over``).
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from switch_app.motion import library_cache
from switch_app.motion.clip import MotionClip
from switch_app.motion.keyframes import (
    FLOOR_GROUPS,
    PLANTED_W,
    Timeline,
    clip_from_timeline,
    foot_poses,
    pelvis_pose,
    rig,
    standing_channels,
)
from switch_app.motion.library import MotionLibrary
from switch_app.motion.roll_over import roll_over
from switch_app.robot import g1

FPS = 50.0
SKILL_NAMES = ("stand", "walk", "kick", "kungfu", "dance", "lie_down", "get_up")
"""The skills of ``builtin`` in library order, the library the shipped policy runs on."""
BUILTIN_SKILLS = {"builtin": SKILL_NAMES, "builtin-roll": (*SKILL_NAMES, "roll_over")}
"""Skills of each built-in library. ``builtin-roll`` adds ``roll_over`` (face down onto the
back, ``motion.roll_over``); it becomes ``builtin`` once a policy trained on it ships (the
runtime refuses a library whose skill names differ from the policy's)."""

# -- standing ----------------------------------------------------------------------------
FOOT_CENTRE = np.array([0.032, 0.0])
"""Balance point of a foot relative to its ankle body, horizontal, m: where the default
stance puts the COM (the foot outline's centre is 6 mm further forward)."""
BALANCE_TOWARD = 0.9
"""Fraction of the way from mid-feet to the stance foot the COM goes before a foot lifts:
fully over the foot, the lifted leg would lean out further than the ankle roll allows."""
ZMP_LEAD = 0.03
"""How far a weight shift may put the inverted-pendulum ZMP ahead of (or behind) the COM, m.

A shift's duration is set from its length so that the minimum-jerk profile's peak
acceleration stays under ``g * ZMP_LEAD / COM_HEIGHT``: a faster shift asks the feet for a
ZMP beyond the stance foot's edge, and the robot tips over it however well it tracks."""
COM_HEIGHT = 0.66
"""COM height of the (slightly dipped) standing G1, m; sets the pendulum's time scale."""
MIN_JERK_PEAK = 10.0 / np.sqrt(3.0)
"""Peak acceleration of a minimum-jerk blend over distance d and time T, in units of d/T^2."""
PLANTED = PLANTED_W
"""IK weight of a foot's position, and of its orientation while it is on the floor."""
AIR_ROT_WEIGHT = 0.3
"""IK weight of a lifted foot's orientation: loose, so a swinging leg need not stay flat."""
LIFT = 0.05
"""Swing-foot clearance, m: the foot rises straight up, moves, and comes straight down."""
WALK_DIP = 0.035
"""How much lower the pelvis is while walking than standing, m."""
HORSE_DEPTH = 0.2
"""How much the pelvis sinks in the horse stance, m."""

# -- ground ------------------------------------------------------------------------------
SQUAT_HEIGHT = 0.40
"""Pelvis height in the balanced squat of lie_down/get_up, m."""
CROUCH_COM_BACK = 0.05
"""How far behind the feet's balance point (FOOT_CENTRE) the COM stays in the crouch, m.

The crouch is the deepest squat, knees fully bent, torso and arms reaching forward, where
the seat just touches the floor right behind the heels. The seat lands and lifts off there,
so the feet carry the body alone only with the COM over them (about 4.5 cm inside the heel
edge); sitting further back the seat cannot lift without the robot tipping back onto it."""
CROUCH_TIME = 3.0
"""Duration of the squat-to-crouch descent (and of get_up's rise back to the squat), s."""
SIT_BACK = 0.18
"""How far behind the ankles the pelvis sits on the floor in get_up (leaning back from the
crouch), m."""
SIT_PITCH = -0.6
"""Pelvis pitch target of the sitting pose get_up lies down from (leaning back), rad: it sets
get_up's lying first frame (and so roll_over, recorded from it). get_up sits up into
lie_down's more upright pose instead (``GET_UP_SIT``)."""
LIE_DOWN_SIT_BACK = 0.22
"""SIT_BACK of lie_down's sitting pose, m: 4 cm further back than get_up's, so the hip can
pitch the pelvis up to LIE_DOWN_SIT_PITCH without reaching its limit."""
LIE_DOWN_SIT_PITCH = -0.45
"""SIT_PITCH of lie_down's sitting pose, rad: more upright than get_up's (-0.6).

While lie_down stretches one leg out, seat and the other heel carry the body. With the
pelvis back at 34 deg the session-5 policy (v14) tipped onto its back there in level trials
that start on, or hop into, those frames (on its own it sits at 20-26 deg); at 26 deg it
holds them. get_up sits up into this pose too (``GET_UP_SIT``).
"""
GET_UP_SIT = (LIE_DOWN_SIT_BACK, LIE_DOWN_SIT_PITCH)
"""(SIT_BACK, SIT_PITCH) of the pose get_up sits up into and draws its knees up in, m and rad.

Until session 31 get_up sat at SIT_BACK, SIT_PITCH (pelvis back 34 deg): v14 had got up from
more held-out falls with the pelvis that far back (52 % of 64 against 44 % with both
upright). Level trials that started while get_up drew its second knee in (frames 335-370)
then all tipped back onto the floor (v73: 11 of 11, seeds 0-9; 11 of its 48 failed trials),
while the robot coming there from earlier frames sat at 20-26 deg, not 34, and went on. With
lie_down's pose (26 deg) and KNEE_UP_RAISE the same policy, untrained on them, tipped back
(was e-stopped) from 0 of 41 starts on frames 0-725 every 25 and 335-368, commanded to
stand (12 of 41 as before; 2 with lie_down's pose at FOOT_RAISE). From 64 held-out falls it
got up as often as before (31 of 49 on the back). Its lying first frame stays SIT_*'s, so
roll_over is unchanged.

The static check disagrees: the whole-body COM passes 1.2 cm outside seat and right heel as
the left foot lifts here (``quality.seated_support_margins``; 0.6 cm at 34 deg), over the
hull's front edge, toward the lifting foot. Rolling the waist further toward the right heel
for that knee (0.45 rad, not KNEE_UP_ROLL) brought it to 0.5 cm, and 8 of the 41 starts
tipped back."""
LIE_PITCH = -1.35
"""Pelvis pitch approaching lying on the back; the floor tasks settle the rest, rad."""
FOOT_RAISE = 0.06
"""How high lying feet lift off the floor to move without sliding, m."""
KNEE_UP_RAISE = 0.03
"""How high get_up's feet lift while its knees come up, m. At FOOT_RAISE, from lie_down's
upright sitting pose (``GET_UP_SIT``), the hip drawing the foot in reached its pitch limit
(-2.53 rad) and left it at the plant with a 112 rad/s^2 step; here the hip stays 0.08 rad
short of it."""
GROUND_W = np.array([30.0, 30.0, 30.0, 30.0, 30.0, 30.0])
"""IK weights (x y z, rotation about x y z) of the pelvis pose on the ground: it leads."""
SEATED_W = np.array([30.0, 30.0, 0.0, 30.0, 30.0, 30.0])
"""Pelvis weights once the seat rests on the floor: its floor task sets the height."""
LYING_W = np.array([30.0, 30.0, 0.0, 30.0, 1.0, 30.0])
"""Pelvis weights lying on the back: floor tasks set height and pitch; roll and yaw held."""
LYING_POSTURE_W = np.array([1.0, 3.0, 3.0])
"""Posture weights (legs, waist, arms) while the lying legs move in the air: a foot
position task leaves a leg three free dofs, and a firmer posture keeps them in place."""


def posture(base: np.ndarray | None = None, **joints: float) -> np.ndarray:
    """Return a (29,) joint pose: ``base`` (default stance) with named joints set.

    Joint names drop the ``_joint`` suffix, e.g. ``posture(left_knee=1.2)``.
    """
    names = g1.robot_cfg().joint_names
    q = (g1.robot_cfg().default_joint_pos if base is None else base).copy()
    for k, v in joints.items():
        q[names.index(f"{k}_joint")] = v
    return q


def arms(
    base: np.ndarray, side: str, pitch: float, roll: float, yaw: float, elbow: float
) -> np.ndarray:
    """Return ``base`` with one arm's shoulder pitch/roll/yaw and elbow set (roll mirrored)."""
    s = "left" if side == "l" else "right"
    r = roll if side == "l" else -roll
    kw = {f"{s}_shoulder_pitch": pitch, f"{s}_shoulder_roll": r, f"{s}_shoulder_yaw": yaw}
    return posture(base, **kw, **{f"{s}_elbow": elbow})


def _support_centre(tl: Timeline, side: str) -> np.ndarray:
    """Return the horizontal centre of a foot's support at the timeline's last key."""
    return tl.value(f"{side}foot")[:2] + FOOT_CENTRE


def shift_duration(distance: float, shortest: float = 0.0) -> float:
    """Return the time a COM shift of ``distance`` m needs to keep the ZMP within ZMP_LEAD, s."""
    need = np.sqrt(MIN_JERK_PEAK * COM_HEIGHT * distance / (9.81 * ZMP_LEAD))
    return float(max(shortest, np.ceil(need * 10.0) / 10.0))


def shift_com(tl: Timeline, side: str | None, toward: float = 1.0, shortest: float = 0.0) -> float:
    """Move the COM over one foot (``side`` 'l'/'r') or midway between both (None).

    The shift lasts :func:`shift_duration` of its length (at least ``shortest`` s); returns
    that duration, so side-by-side channels can be given the same one.
    """
    mid = 0.5 * (_support_centre(tl, "l") + _support_centre(tl, "r"))
    goal = mid if side is None else mid + toward * (_support_centre(tl, side) - mid)
    duration = shift_duration(float(np.linalg.norm(goal - tl.value("com"))), shortest)
    tl.move(duration, com=goal)
    return duration


def step(
    tl: Timeline,
    side: str,
    dxy: tuple[float, float],
    times: tuple[float, float, float] = (0.3, 0.45, 0.3),
) -> None:
    """Lift one foot straight up, move it by ``dxy`` and set it down flat (the COM stays).

    The foot may tilt while it travels (its orientation task relaxes to AIR_ROT_WEIGHT) and
    is flat again before it comes down.
    """
    foot, w = f"{side}foot", f"w_{side}foot"
    up = tl.value(foot)
    up[2] += LIFT
    tl.move(times[0], **{foot: up, w: [PLANTED, AIR_ROT_WEIGHT]})
    up[:2] += dxy
    tl.move(times[1], **{foot: up, w: [PLANTED, PLANTED]})
    up[2] -= LIFT
    tl.move(times[2], **{foot: up})


def stand() -> MotionClip:
    """Build quiet standing: a small COM sway and slow breathing-like arm motion, 4 s."""
    tl = Timeline(standing_channels())
    q0, c0, p0 = tl.value("joints"), tl.value("com"), tl.value("pelvis")
    sway = [(0.012, 0.006), (-0.008, -0.008), (0.006, 0.01), (0.0, 0.0)]
    tl.wait(0.3)
    for i, (dx, dy) in enumerate(sway):
        breathe = 0.04 * (1 - 2 * (i % 2)) if i < 3 else 0.0
        q = posture(q0, left_shoulder_pitch=q0[15] + breathe, right_shoulder_pitch=q0[22] + breathe)
        p = p0 + np.array([0, 0, -0.006 * (i < 3) * (i % 2 == 0), 0, 0, 0])
        tl.move(0.85, com=c0 + [dx, dy], joints=q, pelvis=p)
    tl.wait(0.3)
    return clip_from_timeline("stand", tl, FPS, tags=("idle",))


def walk() -> MotionClip:
    """Build four slow steps forward (0.15 m apart) with quasi-static weight shifts, ~13 s."""
    tl = Timeline(standing_channels())
    q0, p0 = tl.value("joints"), tl.value("pelvis")
    tl.wait(0.3)
    # Walk on slightly more bent knees: the swing leg needs the reach to lift behind the body.
    tl.move(0.6, pelvis=p0 - [0, 0, WALK_DIP, 0, 0, 0], advance=False)
    for side, dx in (("l", 0.15), ("r", 0.30), ("l", 0.30), ("r", 0.15)):
        stance = "r" if side == "l" else "l"
        swing = 0.15 if side == "l" else -0.15  # the arm opposite the swing leg goes forward
        q = posture(q0, left_shoulder_pitch=0.2 + swing, right_shoulder_pitch=0.2 - swing)
        tl.move(0.6, joints=q, advance=False)
        shift_com(tl, stance, toward=BALANCE_TOWARD)
        step(tl, side, (dx, 0.0))
    tl.move(0.7, joints=q0, pelvis=p0, advance=False)
    shift_com(tl, None)
    tl.wait(0.3)
    return clip_from_timeline("walk", tl, FPS, tags=("locomotion",))


def _lifted(tl: Timeline, side: str, dz: float = LIFT) -> np.ndarray:
    """Return a foot's last pose raised straight up by ``dz``."""
    f = tl.value(f"{side}foot")
    f[2] += dz
    return f


KICK_GUARD = ((-0.4, 0.9, 0.0, 0.2), (0.3, -0.3, 0.0, 1.2))
"""Shoulder pitch/roll/yaw and elbow of the left and right arm while kicking: the left arm
out to the stance side and the right one across the chest carry part of the weight shift,
so the stance ankle rolls less for the COM to reach the foot's centre."""
KICK_TOWARD = 0.98
"""BALANCE_TOWARD of the kick's shift onto the left foot. The kick stands on one leg for
3.4 s; at 0.9 the COM had 2.3 cm to the foot's inner edge and the policy fell over it in
half the starts (session 4). With the arms out the stance ankle keeps 0.05 rad from its
roll limit even at 0.98 (0.04 at 0.9 with the old arms), and the COM margin is 3.3 cm."""
KICK_SHIFT_S = 1.6
"""Shortest weight shift onto and off the stance foot, s: longer than the ZMP_LEAD timing
(1.3 s), so the shift's deceleration does not push the ZMP to the foot's outer edge."""


KICK_REACH = np.array([0.40, 0.05, 0.30, 0.0, -0.7, 0.0])
"""Kicking foot at full extension relative to its rest pose (x, y, z m; roll, pitch, yaw
rad). Every policy so far lost the kick sideways there, COM drifting toward the kicking
leg until its foot touched down early (v8 69 %, v12 50 %, v13 44 % of starts completed);
session 5 lowered it from 0.50 m forward, 0.42 m up, and slowed the extension."""
KICK_EXTEND_S = 0.8
"""Duration of the extension and of the retraction back to the chamber, s (was 0.65)."""


def kick() -> MotionClip:
    """Build a slow right front kick from a balanced left stance: chamber, extend, ~7.6 s."""
    tl = Timeline(standing_channels())
    q0, p0, rest = tl.value("joints"), tl.value("pelvis"), tl.value("rfoot")
    guard = arms(arms(q0, "l", *KICK_GUARD[0]), "r", *KICK_GUARD[1])
    tl.wait(0.3)
    tl.move(0.8, joints=guard, pelvis=p0 - [0, 0, 0.03, 0, 0, 0], advance=False)
    shift_com(tl, "l", toward=KICK_TOWARD, shortest=KICK_SHIFT_S)
    up = _lifted(tl, "r", 0.1)
    tl.move(0.4, rfoot=up, w_rfoot=[PLANTED, AIR_ROT_WEIGHT])
    # Chamber: knee up, foot under it; then extend the leg so the sole pushes forward.
    chamber = rest + [0.14, 0.03, 0.28, 0.0, 0.0, 0.0]
    tl.move(0.6, rfoot=chamber)
    tl.move(KICK_EXTEND_S, rfoot=rest + KICK_REACH)  # sole forward
    tl.wait(0.25)
    tl.move(KICK_EXTEND_S, rfoot=chamber)
    tl.move(0.6, rfoot=up, w_rfoot=[PLANTED, PLANTED])
    tl.move(0.4, rfoot=rest)
    tl.move(0.8, joints=q0, pelvis=p0, advance=False)
    shift_com(tl, None, shortest=KICK_SHIFT_S)
    tl.wait(0.3)
    return clip_from_timeline("kick", tl, FPS, tags=("strike",))


def _punch(base: np.ndarray, side: str) -> np.ndarray:
    """Return ``base`` with one arm punching straight forward at shoulder height."""
    return arms(base, side, -1.45, 0.15, 0.0, 1.45)


def kungfu() -> MotionClip:
    """Build kungfu: sink into a horse stance, six alternating punches, rise, ~7 s.

    The stance keeps the default foot width: a quasi-static step out to the side is beyond
    the G1's +-15 deg ankle roll (the lifted leg would have to lean out more than that).
    """
    tl = Timeline(standing_channels())
    q0, p0 = tl.value("joints"), tl.value("pelvis")
    fists = arms(arms(q0, "l", 0.6, 0.15, 0.0, 0.6), "r", 0.6, 0.15, 0.0, 0.6)
    horse = posture(
        fists, left_hip_pitch=-1.0, left_hip_roll=0.12, left_knee=1.7, left_ankle_pitch=-0.7
    )
    horse = posture(horse, right_hip_pitch=-1.0, right_hip_roll=-0.12, right_knee=1.7)
    horse = posture(horse, right_ankle_pitch=-0.7)
    tl.wait(0.3)
    tl.move(1.3, joints=horse, pelvis=p0 + [0, 0, -HORSE_DEPTH, 0, 0.1, 0])
    for i, side in enumerate("rlrlrl"):
        yaw = 0.3 if side == "r" else -0.3  # turn the chest into the punch
        tl.move(0.55 if i == 0 else 0.6, joints=posture(_punch(horse, side), waist_yaw=yaw))
    tl.move(0.6, joints=horse)
    tl.move(1.3, joints=q0, pelvis=p0)
    tl.wait(0.3)
    return clip_from_timeline("kungfu", tl, FPS, tags=("strike",))


def dance() -> MotionClip:
    """Build a dance: side-to-side sways with arm waves, then a forward toe tap, ~12.7 s."""
    tl = Timeline(standing_channels())
    q0, p0 = tl.value("joints"), tl.value("pelvis")
    dip = p0 - [0, 0, 0.04, 0, 0, 0]
    tl.wait(0.3)
    for side in "rlrl":
        other = "l" if side == "r" else "r"
        q = arms(arms(q0, side, -2.6, 0.35, 0.0, 1.4), other, 0.0, 1.1, 0.0, 1.2)
        q = posture(q, waist_yaw=0.2 if side == "l" else -0.2)
        tl.move(0.5, pelvis=dip, advance=False)
        tl.move(1.0, joints=q, advance=False)
        shift_com(tl, side, toward=0.6)
        tl.move(0.5, pelvis=p0)
    tl.move(0.7, joints=arms(arms(q0, "l", -0.6, 0.9, 0.0, 0.4), "r", -0.6, 0.9, 0.0, 0.4))
    tl.move(0.7, joints=q0, advance=False)
    shift_com(tl, "l", toward=BALANCE_TOWARD)
    step(tl, "r", (0.12, 0.0))
    tl.wait(0.2)
    step(tl, "r", (-0.12, 0.0))
    shift_com(tl, None)
    tl.wait(0.3)
    return clip_from_timeline("dance", tl, FPS, tags=("expressive",))


def floor(**weights: float) -> np.ndarray:
    """Return the ``floor`` channel: IK weights pinning named geom groups' lowest points to z=0."""
    return np.array([weights.get(g, 0.0) for g in FLOOR_GROUPS])


def _squat_pose(q0: np.ndarray, p0: np.ndarray) -> dict[str, np.ndarray]:
    """Return channels of a deep, balanced squat with the arms reaching forward."""
    reach = arms(arms(q0, "l", -1.3, 0.2, 0.0, 1.3), "r", -1.3, 0.2, 0.0, 1.3)
    legs = posture(reach, left_hip_pitch=-1.9, left_knee=2.2, left_ankle_pitch=-0.8)
    legs = posture(legs, right_hip_pitch=-1.9, right_knee=2.2, right_ankle_pitch=-0.8)
    return {"joints": legs, "pelvis": p0 + [0, 0, SQUAT_HEIGHT - p0[2], 0, 0.55, 0]}


def _crouch_joints(q0: np.ndarray) -> np.ndarray:
    """Return the posture of the crouch: legs folded, torso leaning forward, arms reaching."""
    reach = arms(arms(q0, "l", -1.6, 0.2, 0.0, 0.3), "r", -1.6, 0.2, 0.0, 0.3)
    legs = posture(reach, left_hip_pitch=-2.3, left_knee=2.7, left_ankle_pitch=-0.4)
    legs = posture(legs, right_hip_pitch=-2.3, right_knee=2.7, right_ankle_pitch=-0.4)
    return posture(legs, waist_pitch=0.5)


def _crouch_pose(
    tl: Timeline, q0: np.ndarray, com_back: float = CROUCH_COM_BACK
) -> dict[str, np.ndarray]:
    """Return the crouch's channels: the COM over the feet and the seat on the floor.

    Probed with the pelvis height and pitch free and the seat's floor task on, so the
    pelvis target it returns puts the seat on the floor without that task.

    Args:
        tl: the timeline whose last key places the feet.
        q0: the standing posture the crouch's arms and legs are set from.
        com_back: how far behind the feet's balance point the COM goes, m.

    """
    mid = 0.5 * (_support_centre(tl, "l") + _support_centre(tl, "r"))
    com = mid - [com_back, 0.0]
    joints = _crouch_joints(q0)
    free = np.array([0.0, 0.0, 0.0, 3.0, 0.0, 3.0])
    seated = {**tl.last(), "joints": joints, "com": com, "w_pelvis": free}
    q = tl.probe({**seated, "floor": floor(seat=100.0)})
    return {"joints": joints, "com": com, "pelvis": pelvis_pose(q)}


def _com_xy(qpos: np.ndarray) -> np.ndarray:
    """Return the horizontal whole-body COM of a qpos, m."""
    model = rig().model
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    return data.subtree_com[0, :2].copy()


def _sit_joints(q0: np.ndarray) -> np.ndarray:
    """Return the posture of sitting on the floor, knees up, arms reaching to the knees."""
    fwd = arms(arms(q0, "l", -0.9, 0.25, 0.0, 1.3), "r", -0.9, 0.25, 0.0, 1.3)
    legs = posture(fwd, left_hip_pitch=-1.6, left_knee=2.1, left_ankle_pitch=-0.3)
    return posture(legs, right_hip_pitch=-1.6, right_knee=2.1, right_ankle_pitch=-0.3)


def _hook_joints(q0: np.ndarray) -> np.ndarray:
    """Return the posture of lying on the back, knees up, arms along the body."""
    side = arms(arms(q0, "l", 0.0, 0.25, 0.0, 1.45), "r", 0.0, 0.25, 0.0, 1.45)
    legs = posture(side, left_hip_pitch=-1.0, left_knee=2.0, left_ankle_pitch=-0.3)
    return posture(legs, right_hip_pitch=-1.0, right_knee=2.0, right_ankle_pitch=-0.3)


def _crouch_down(tl: Timeline, q0: np.ndarray) -> None:
    """From the squat, sink into the crouch, the COM task leading: the seat reaches the floor.

    The COM stays over the feet throughout; the seat's floor task comes on near the floor.
    """
    tl.move(0.8, delay=CROUCH_TIME - 0.8, floor=floor(seat=100.0), advance=False)
    tl.move(CROUCH_TIME, **_crouch_pose(tl, q0))
    tl.wait(0.2)


def _sit_down(tl: Timeline, q0: np.ndarray, back: float, pitch: float) -> None:
    """From the crouch, lean back onto the seat: balance is let go once the seat carries."""
    x = tl.value("lfoot")[0] - back
    tl.move(1.2, w_com=[0.0], w_pelvis=SEATED_W, advance=False)
    com = tl.value("com")  # a key of its own, retargeted below
    tl.move(2.4, joints=_sit_joints(q0), pelvis=[x, 0, 0.15, 0, pitch, 0], com=com)
    q = tl.probe()
    tl.retarget("pelvis", pelvis_pose(q))
    # The (weightless) COM target follows, so get_up can fade the COM task back in from it.
    tl.retarget("com", _com_xy(q))


def _lie_down_timeline(
    back: float = SIT_BACK, pitch: float = SIT_PITCH, hold_squat: bool = True
) -> tuple[Timeline, dict[str, dict[str, np.ndarray]]]:
    """Return lie_down's timeline and its channel values at the squat, sit and lying keys.

    Args:
        back: how far behind the ankles the pelvis sits, m (lie_down: LIE_DOWN_SIT_BACK).
        pitch: the sitting pelvis' pitch target, rad (lie_down: LIE_DOWN_SIT_PITCH).
        hold_squat: stop in the squat on the way down (get_up's keys); without it the
            descent passes the squat in motion (lie_down).

    """
    tl = Timeline(standing_channels())
    q0, p0 = tl.value("joints"), tl.value("pelvis")
    poses = {}
    tl.wait(0.3)
    tl.move(1.8, **_squat_pose(q0, p0))
    tl.retarget("pelvis", pelvis_pose(tl.probe()))
    poses["squat"] = tl.last()
    t_squat = tl.cursor
    _crouch_down(tl, q0)
    poses["crouch"] = tl.last()
    if not hold_squat:
        tl.pass_through(t_squat, "joints", "pelvis", "com")
    _sit_down(tl, q0, back, pitch)
    poses["sit"] = tl.last()
    _legs_out(tl, q0)
    _lie_back_straight(tl, q0)
    poses["lying"] = tl.last()
    tl.wait(0.3)
    return tl, poses


def _straight_joints(q0: np.ndarray, hip: float) -> np.ndarray:
    """Return the posture of lying with straight legs (hip pitch ``hip``) and arms along."""
    side = _hook_joints(q0)
    legs = posture(side, left_hip_pitch=hip, left_knee=0.2, left_ankle_pitch=0.0)
    return posture(legs, right_hip_pitch=hip, right_knee=0.2, right_ankle_pitch=0.0)


LIE_DOWN_HOLDS_SQUAT = True
"""Whether the built-in lie_down stops in the squat on its way down (see ``lie_down``).

The shipped policy (v29) was trained on the held squat; flipping this changes the library
(its hash, the graph's edges) and needs a fine-tune (session 12: v34, see TRAINING.md)."""


def lie_down(hold_squat: bool = LIE_DOWN_HOLDS_SQUAT) -> MotionClip:
    """Build lie_down: squat, crouch, lean back onto the seat, stretch legs, lie back, ~14 s.

    A robot started at rest in the held squat cannot stay there (session 11): v29 dropped
    to 0.19 m within 0.25 s, PD to the reference alone sank to 0.22 m within 0.6 s, and 5
    of 300 level trials failed there. v29 does not carry the via squat either, untrained: it
    sinks upright, ahead of the reference (session 12). Dropping the squat key instead (one
    blend from standing to the crouch) leans the pelvis back with the COM over the ankles,
    and the robot tipped back. get_up stops in the squat on its way up either way.

    Args:
        hold_squat: stop in the squat (root 0.40 m, at rest over frames 100-145). Without
            it the squat is a via key of the descent (``Timeline.pass_through``), passed
            sinking at 0.13 m/s and leaning forward as when held (pelvis pitch 0.55 rad, COM
            3 cm ahead of the ankles).

    """
    tl = _lie_down_timeline(LIE_DOWN_SIT_BACK, LIE_DOWN_SIT_PITCH, hold_squat)[0]
    return clip_from_timeline("lie_down", tl, FPS, tags=("ground",))


GET_UP_HOLD_S = 1.5
"""Time get_up lies still before it sits up, s: a robot that fell and was damped has its
limbs wherever they landed and needs the time to lay them out (arms along the body, legs
straight) before the straight-legged sit-up can work (0.3 s until session 5)."""
SIT_UP_TIME = 2.2
"""Duration of get_up's straight-legged sit-up from lying to sitting, s."""
KNEE_TIME = (0.3, 0.85, 0.25)
"""Heel lift, draw-in and plant durations of each leg's knee-up, s."""
KNEE_UP_LEAN = 0.3
"""Waist pitch leaning the torso forward while the knees come up, rad."""
KNEE_UP_ROLL = 0.3
"""Waist roll toward the planted leg while the other knee comes up, rad: with one heel
lifted, seat and planted heel carry the body, and the roll moves the COM over them."""
REACH = (-0.5, 0.2, 0.0, 1.5)
"""Shoulder pitch/roll/yaw and elbow of the arms reaching along the thighs to the knees."""
ROLL_TIME = 0.6
"""Duration of the waist roll over to the other planted foot between the knees, s."""
RISE_COM_BACK = CROUCH_COM_BACK
"""How far behind the feet's balance point the COM is when get_up's seat lifts off, m.

At CROUCH_COM_BACK (shipped) get_up leans into lie_down's own crouch, the COM 5 cm behind
the balance point, 4.5 cm inside the heel edge. Less leans the torso further forward before
the lift-off. At 0.02 the waist pitch reaches its limit (0.52 rad) and the IK jumps there, a
reference step of d 5.4 (the scheduler's A covers 2.5); 0.025 and 0.03 stay below it (0.504,
0.500 rad; largest step 2.02, as shipped). Changing it changes the library (its hash, the
graph's edges) and needs a fine-tune (sessions 17-18, see TRAINING.md)."""
RISE_TIME = CROUCH_TIME
"""Duration of get_up's rise from the crouch to the squat, s (CROUCH_TIME shipped: the seat
lifts at up to 0.16 m/s; 4 s: 0.12)."""


def _sit_up(tl: Timeline, q0: np.ndarray, sit: dict[str, np.ndarray]) -> None:
    """From lying with straight legs, reach forward and sit up, legs still straight.

    The straight legs are the counterweight: the hips lift the upper body (15 kg, about
    41 N m at the start with the arms along it) against the legs (40 N m straight, only
    15 N m with the knees up, where the legs lift off instead); the arms reaching forward
    take some of the upper body's moment off and keep the COM over the seat and legs. The
    pelvis ends where the sitting pose has it, so the bent legs' feet land on its feet.
    """
    knees = arms(arms(tl.value("joints"), "l", *REACH), "r", *REACH)
    tl.move(0.5, joints=knees)
    tl.move(
        0.6, floor=floor(seat=100.0, lfoot=100.0, rfoot=100.0), w_pelvis=SEATED_W, advance=False
    )
    names = g1.robot_cfg().joint_names
    legs = [i for i, n in enumerate(names) if "hip" in n or "knee" in n or "ankle" in n]
    up = sit["joints"].copy()
    up[legs] = _straight_joints(q0, -1.0)[legs]
    # Lean forward and toward the left leg: the right knee comes up first.
    up = posture(up, waist_pitch=KNEE_UP_LEAN, waist_roll=-KNEE_UP_ROLL)
    # The (weightless) COM target goes to the sitting pose's, for get_up to fade in from.
    tl.move(SIT_UP_TIME, joints=up, pelvis=sit["pelvis"], com=sit["com"])
    tl.retarget("pelvis", pelvis_pose(tl.probe()))


def _arm_joints(q: np.ndarray) -> dict[str, float]:
    """Return the arm joints of a posture by name (for :func:`posture`)."""
    names = g1.robot_cfg().joint_names
    return {
        n[: -len("_joint")]: float(q[i])
        for i, n in enumerate(names)
        if "shoulder" in n or "elbow" in n or "wrist" in n
    }


def _knees_up(tl: Timeline, sit: dict[str, np.ndarray]) -> None:
    """From sitting with straight legs, draw the knees up one leg at a time: the sitting pose.

    Each foot lifts (the knee starting to bend), comes in and plants where the sitting pose
    has it while the other heel stays down: seat and one heel carry the body, the torso
    leaning forward and over the planted leg, so the COM stays over that support (with both
    feet lifted the seat alone would have to balance it). A firmer leg posture keeps the
    lifted leg's free dofs in place, as in lie_down's leg extension.
    """
    lift = np.array([0.0, 0.0, KNEE_UP_RAISE, 0.0, 0.0, 0.0])
    names = g1.robot_cfg().joint_names
    t_up, t_in, t_down = KNEE_TIME
    tl.move(0.2, w_post=LYING_POSTURE_W, advance=False)
    for side, other in (("r", "l"), ("l", "r")):
        s = "right" if side == "r" else "left"
        leg = [
            i
            for i, n in enumerate(names)
            if n.startswith(s) and ("hip" in n or "knee" in n or "ankle" in n)
        ]
        tl.move(0.1, floor=floor(seat=100.0, **{f"{other}foot": 100.0}), advance=False)
        if side == "l":  # lean over to the planted right foot, both feet down
            tl.move(ROLL_TIME, joints=posture(tl.value("joints"), waist_roll=KNEE_UP_ROLL))
        start = tl.value("joints")
        bent = start.copy()
        bent[leg] = sit["joints"][leg]
        start[leg] += 0.25 * (bent[leg] - start[leg])
        tl.move(t_up, joints=start, **{f"{side}foot": tl.value(f"{side}foot") + lift})
        tl.move(t_in, joints=bent, **{f"{side}foot": sit[f"{side}foot"] + lift})
        tl.move(t_down, **{f"{side}foot": sit[f"{side}foot"]})
    tl.move(0.3, floor=sit["floor"], w_post=sit["w_post"], advance=False)


def _legs_out(tl: Timeline, q0: np.ndarray) -> None:
    """From sitting, knees up, stretch the legs out one at a time (get_up's knee-up reversed).

    The heels land where straight legs put them from the sitting pelvis (probed); while a
    foot is in the air, seat and the other heel carry the body, the torso leaning forward
    and over the planted leg.
    """
    names = g1.robot_cfg().joint_names
    feet_down = floor(seat=100.0, lfoot=100.0, rfoot=100.0)
    straight = posture(_straight_joints(q0, -1.0), left_knee=OUT_KNEE, right_knee=OUT_KNEE)
    legs = [i for i, n in enumerate(names) if "hip" in n or "knee" in n or "ankle" in n]
    out = tl.value("joints")
    out[legs] = straight[legs]
    free = {"w_lfoot": np.zeros(2), "w_rfoot": np.zeros(2), "floor": feet_down}
    heels = foot_poses(tl.probe({**tl.last(), **free, "joints": out}))
    lift = np.array([0.0, 0.0, FOOT_RAISE, 0.0, 0.0, 0.0])
    t_up, t_out, t_down = LEGS_OUT_TIME
    tl.move(0.2, w_post=LYING_POSTURE_W, advance=False)
    for side, other in (("l", "r"), ("r", "l")):
        s = "right" if side == "r" else "left"
        leg = [i for i in legs if names[i].startswith(s)]
        roll = KNEE_UP_ROLL if side == "l" else -KNEE_UP_ROLL
        tl.move(
            LEGS_ROLL_TIME,
            joints=posture(tl.value("joints"), waist_roll=roll, waist_pitch=KNEE_UP_LEAN),
        )
        tl.move(0.1, floor=floor(seat=100.0, **{f"{other}foot": 100.0}), advance=False)
        bent = tl.value("joints")
        target = bent.copy()
        target[leg] = straight[leg]
        bent[leg] += 0.25 * (target[leg] - bent[leg])
        tl.move(t_up, joints=bent, **{f"{side}foot": tl.value(f"{side}foot") + lift})
        heel = heels[0 if side == "l" else 1]
        tl.move(t_out, joints=target, **{f"{side}foot": heel + lift})
        tl.move(t_down, **{f"{side}foot": heel})
    tl.move(0.1, floor=feet_down, advance=False)


def _lie_back_straight(tl: Timeline, q0: np.ndarray) -> None:
    """From sitting with straight legs, lie back onto the floor (get_up's sit-up reversed).

    The straight legs stay the counterweight while the torso goes down, the arms reaching
    along the thighs; the back's floor task comes on in the last part, then the arms come
    down along the body.
    """
    x = tl.value("pelvis")[0]
    reach = arms(arms(_straight_joints(q0, -0.15), "l", *REACH), "r", *REACH)
    tl.move(
        0.6,
        delay=LIE_BACK_TIME - 0.6,
        floor=floor(seat=100.0, back=100.0, lfoot=100.0, rfoot=100.0),
        advance=False,
    )
    tl.move(0.6, delay=LIE_BACK_TIME - 0.6, w_pelvis=LYING_W, advance=False)
    tl.move(LIE_BACK_TIME, joints=reach, pelvis=[x - 0.05, 0, 0.1, 0, LIE_PITCH, 0])
    tl.retarget("pelvis", pelvis_pose(tl.probe()))
    tl.move(0.3, joints=_straight_joints(q0, -0.15))
    tl.retarget("pelvis", pelvis_pose(tl.probe()))


LEGS_OUT_TIME = (0.3, 0.9, 0.3)
"""Foot lift, stretch-out and heel-down durations of each leg in lie_down, s."""
OUT_KNEE = 0.35
"""Knee angle of the stretched-out legs where the heels land, rad: short of the IK's
straight-knee limit, which a stretching leg would otherwise hit at speed."""
LEGS_ROLL_TIME = 0.35
"""Duration of the waist roll over to the planted foot before each leg stretches out, s."""
LIE_BACK_TIME = 1.8
"""Duration of lie_down's straight-legged lowering of the back, s."""


def get_up(lying: MotionClip | None = None) -> MotionClip:
    """Build get_up from lying on the back: sit up, knees up, crouch, rise, ~15 s.

    It starts from the lying pose of a lie_down that sits at SIT_BACK, SIT_PITCH. The
    built-in lie_down sits more upright (LIE_DOWN_SIT_*) and so lies 5 cm further back with
    the ankles 0.04 rad apart from get_up's first frame: a cross-skill edge of the graph
    joins them. get_up sits up into lie_down's upright sitting pose (``GET_UP_SIT``).

    The sit-up keeps the legs straight: with the knees up the legs are too light a
    counterweight for the upper body, and in physics they lifted instead of the torso.

    Args:
        lying: the lie_down clip whose last frame seeds the IK (built if None).

    """
    lying = lying or lie_down()
    _, poses = _lie_down_timeline()
    stand_ch = standing_channels()
    q0 = stand_ch["joints"]
    tl = Timeline(poses["lying"], q_probe=lying.qpos()[-1])
    tl.wait(GET_UP_HOLD_S)
    # Sit up with the legs straight, arms reaching forward, then draw the knees up.
    sit = _lie_down_timeline(*GET_UP_SIT)[1]["sit"]
    _sit_up(tl, q0, sit)
    _knees_up(tl, sit)
    # Lean forward into the crouch, the seat still carrying: torso and arms forward, the COM
    # comes over the feet before anything lifts (the COM task fades in from where it is).
    crouch, squat = poses["crouch"], poses["squat"]
    tl.move(1.0, w_com=squat["w_com"], w_pelvis=squat["w_pelvis"], advance=False)
    if RISE_COM_BACK != CROUCH_COM_BACK:
        # Probed here, from get_up's own feet: at CROUCH_COM_BACK lie_down's crouch is reused
        # as is, since a fresh probe differs in the last bits and would change the library.
        crouch = _crouch_pose(tl, q0, RISE_COM_BACK)
    tl.move(2.0, joints=crouch["joints"], pelvis=crouch["pelvis"], com=crouch["com"])
    # Rise: the floor task lets go, the seat lifts straight up with the COM over the feet.
    tl.move(0.4, floor=floor())
    tl.move(RISE_TIME, pelvis=squat["pelvis"], joints=squat["joints"], com=squat["com"])
    tl.move(1.8, joints=stand_ch["joints"], pelvis=stand_ch["pelvis"])
    tl.wait(0.3)
    return clip_from_timeline(
        "get_up", tl, FPS, tags=("ground", "recovery"), q_init=lying.qpos()[-1]
    )


_STANDING_SKILLS = {"stand": stand, "walk": walk, "kick": kick, "kungfu": kungfu, "dance": dance}


def build_builtin_library(name: str = "builtin") -> MotionLibrary:
    """Build the built-in library ``name`` (deterministic, a few seconds).

    ``builtin``: the seven skills from their keyframes; ``builtin-roll``: the same seven and
    ``roll_over``, recorded in MuJoCo after them.
    """
    if name not in BUILTIN_SKILLS:
        raise KeyError(f"no built-in library {name!r}; expected one of {sorted(BUILTIN_SKILLS)}")
    clips = {n: make() for n, make in _STANDING_SKILLS.items()}
    clips["lie_down"] = lie_down()
    clips["get_up"] = get_up(clips["lie_down"])
    if "roll_over" in BUILTIN_SKILLS[name]:
        clips["roll_over"] = roll_over(clips["get_up"])
    return MotionLibrary(name, tuple(clips[n] for n in BUILTIN_SKILLS[name]))


def builtin_library(name: str = "builtin") -> MotionLibrary:
    """Return a built-in library, loaded or built once per process and shared.

    It comes from the on-disk cache (``library_cache``) where an entry for the current
    source exists and checks out; otherwise it is built and the entry written. Its arrays
    are read-only, so no caller can change the frames every other one reads.
    """
    return _shared_library(name)  # one cache key per library, however it is called


@functools.cache
def _shared_library(name: str) -> MotionLibrary:
    key = library_cache.source_key(name)
    folder = library_cache.cache_folder(name, key)
    library = library_cache.read_cached(folder, key)
    if library is None:
        library = build_builtin_library(name)
        library_cache.write_cached(folder, key, library)
    for clip in library.clips:
        clip.lock()
    return library
