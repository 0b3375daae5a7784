"""Kinematic-quality figures of clips: slide, penetration, limits, balance (layer: motion).

Pure functions over a clip's qpos and MuJoCo FK; the built-in skill tests and
``benchmarks/builtin_quality.py`` both use them, so the figures they print are the ones tested.
Collision geoms are spheres and capsules; a geom's "lowest point" is its lowest surface point.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass

import mujoco
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from switch_app.motion.clip import MotionClip
from switch_app.motion.ik import lowest_points
from switch_app.robot import g1

CONTACT_HEIGHT = 0.01
"""Foot in contact for the slide figure: its lowest point is below this height, m."""
STATIC_COM_SPEED = 0.1
"""A standing frame is static when the COM speed is below this around it, m/s."""
STATIC_WINDOW = 5
"""Half-width of the window the COM speed must stay slow in, frames (0.1 s at 50 fps)."""
TOUCH_HEIGHT = 0.015
"""A collision geom touches the floor (for the seated support) below this height, m."""
BACK_OFF = 0.02
"""The back is off the floor when its (torso, head) geoms' lowest point is above this, m."""


@dataclass(frozen=True)
class ClipGeometry:
    """Per-frame geometry of a clip recomputed by FK."""

    lowest_z: np.ndarray
    """(T,) lowest point of any robot collision geom, m."""
    foot_lowest_z: np.ndarray
    """(T, 2) lowest point of the left/right foot geoms, m."""
    nonfoot_lowest_z: np.ndarray
    """(T,) lowest point of the collision geoms that are not feet, m."""
    foot_xy: np.ndarray
    """(T, 2, 2) left/right foot body position, horizontal, m."""
    foot_points_xy: np.ndarray
    """(T, 2, P, 2) foot capsule segment end points (P = 2 per capsule), horizontal, m."""
    foot_radius: float
    """Radius of the foot capsules, m."""
    com: np.ndarray
    """(T, 3) whole-body centre of mass, m."""
    zmp: np.ndarray
    """(T, 2) zero-moment point the motion asks of the floor (inverse dynamics), m."""


def _geom_ids(model: mujoco.MjModel, pattern: str) -> np.ndarray:
    rx = re.compile(pattern)
    names = [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or "" for i in range(model.ngeom)
    ]
    return np.array([i for i, n in enumerate(names) if rx.search(n)], dtype=np.int64)


def _capsule_ends(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> np.ndarray:
    """Return (2 * n, 3) world end points of capsule segments."""
    axis = data.geom_xmat[geoms].reshape(-1, 3, 3)[:, :, 2] * model.geom_size[geoms, 1:2]
    c = data.geom_xpos[geoms]
    return np.concatenate([c + axis, c - axis])


def clip_geometry(clip: MotionClip, model: mujoco.MjModel | None = None) -> ClipGeometry:
    """Recompute collision-geom heights, foot outlines and the COM for every frame."""
    model = model or g1.load_model(copy=False)
    cfg = g1.robot_cfg()
    coll = _geom_ids(model, cfg.collision_geoms)
    feet = [_geom_ids(model, cfg.left_foot_geoms), _geom_ids(model, cfg.right_foot_geoms)]
    nonfoot = np.setdiff1d(coll, np.concatenate(feet))
    foot_bodies = g1.body_ids(model, cfg.feet)
    data = mujoco.MjData(model)
    qpos = clip.qpos()
    t = len(qpos)
    low, flow, nlow = np.zeros(t), np.zeros((t, 2)), np.zeros(t)
    pts = np.zeros((t, 2, 2 * len(feet[0]), 2))
    com = np.zeros((t, 3))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        low[i] = lowest_points(model, data, coll)[:, 2].min()
        nlow[i] = lowest_points(model, data, nonfoot)[:, 2].min()
        for k in range(2):
            flow[i, k] = lowest_points(model, data, feet[k])[:, 2].min()
            pts[i, k] = _capsule_ends(model, data, feet[k])[:, :2]
        com[i] = data.subtree_com[0]
    return ClipGeometry(
        lowest_z=low,
        foot_lowest_z=flow,
        nonfoot_lowest_z=nlow,
        foot_xy=data_foot_xy(clip, foot_bodies),
        foot_points_xy=pts,
        foot_radius=float(model.geom_size[feet[0][0], 0]),
        com=com,
        zmp=zmp_inverse_dynamics(qpos, clip.fps, model, data),
    )


def data_foot_xy(clip: MotionClip, foot_bodies: np.ndarray) -> np.ndarray:
    """Return (T, 2, 2) horizontal foot body positions from the clip (body index = id - 1)."""
    return clip.body_pos_w[:, foot_bodies - 1, :2]


def max_foot_slide(foot_xy: np.ndarray, contact: np.ndarray) -> float:
    """Return the largest horizontal drift of a foot from where each contact phase began, m.

    Args:
        foot_xy: (T, 2, 2) foot positions.
        contact: (T, 2) bool contact per foot.

    """
    worst = 0.0
    for k in range(contact.shape[1]):
        start = None
        for t in range(len(contact)):
            if not contact[t, k]:
                start = None
                continue
            start = t if start is None else start
            worst = max(worst, float(np.linalg.norm(foot_xy[t, k] - foot_xy[start, k])))
    return worst


def support_margin(point_xy: np.ndarray, support_xy: np.ndarray, radius: float = 0.0) -> float:
    """Return how far a point lies inside the hull of ``support_xy`` (n, 2) grown by ``radius``.

    In m; negative outside, where it is a lower bound on the distance to the hull.
    """
    hull = ConvexHull(support_xy)
    # equations: (nf, 3) outward unit normals n and offsets d with n.x + d <= 0 inside.
    return float(radius - np.max(hull.equations[:, :2] @ point_xy + hull.equations[:, 2]))


def max_joint_accel(joint_pos: np.ndarray, fps: float) -> float:
    """Return the largest |second finite difference| of the joint angles (T, J), rad/s^2."""
    if len(joint_pos) < 3:
        return 0.0
    acc = (joint_pos[2:] - 2.0 * joint_pos[1:-1] + joint_pos[:-2]) * fps * fps  # (T-2, J)
    return float(np.abs(acc).max())


def joint_limit_excess(joint_pos: np.ndarray, model: mujoco.MjModel) -> float:
    """Return the largest excursion of any joint beyond ``model.jnt_range``, rad (0 if none)."""
    rng = model.jnt_range[1:]  # (29, 2): joint 0 is the free root
    over = np.maximum(joint_pos - rng[:, 1], rng[:, 0] - joint_pos)
    return float(max(over.max(), 0.0))


def pose_distance(qpos: np.ndarray, ref: np.ndarray) -> float:
    """Return max(joint L-inf rad, root height diff m, root tilt rad) ignoring xy and yaw."""
    dz = abs(qpos[2] - ref[2])
    up = _up_axis(qpos[3:7]), _up_axis(ref[3:7])
    tilt = float(np.arccos(np.clip(np.dot(*up), -1.0, 1.0)))
    return float(max(np.abs(qpos[7:] - ref[7:]).max(), dz, tilt))


def _up_axis(quat_wxyz: np.ndarray) -> np.ndarray:
    """Return the body z axis in the world for a wxyz quaternion."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat_wxyz)
    return mat.reshape(3, 3)[:, 2]


def com_margins(geom: ClipGeometry, fps: float, max_speed: float = STATIC_COM_SPEED) -> np.ndarray:
    """Return (T,) COM support margins in static standing frames, NaN elsewhere, m.

    A frame is standing when a foot touches (lowest point < CONTACT_HEIGHT) and no other
    geom is within 2 cm of the floor; it is static when the COM speed stays below
    ``max_speed`` from STATIC_WINDOW frames before to STATIC_WINDOW frames after it (pass
    ``np.inf`` for every standing frame). The support is the hull of the touching feet's
    capsule segments grown by their radius.
    """
    contact = geom.foot_lowest_z < CONTACT_HEIGHT
    speed = np.linalg.norm(np.gradient(geom.com, 1.0 / fps, axis=0), axis=1)
    pad = np.pad(speed, STATIC_WINDOW, mode="edge")
    window = np.lib.stride_tricks.sliding_window_view(pad, 2 * STATIC_WINDOW + 1).max(axis=1)
    static = contact.any(axis=1) & (geom.nonfoot_lowest_z > 0.02) & (window < max_speed)
    out = np.full(len(contact), np.nan)
    for t in np.flatnonzero(static):
        pts = geom.foot_points_xy[t, contact[t]].reshape(-1, 2)
        out[t] = support_margin(geom.com[t, :2], pts, geom.foot_radius)
    return out


def seated_support_margins(qpos: np.ndarray, model: mujoco.MjModel | None = None) -> np.ndarray:
    """Return (T,) whole-body COM margins over everything on the floor while sitting, NaN else, m.

    A frame counts when the back (torso and head geoms) is off the floor (above BACK_OFF)
    and a geom other than the feet touches it (seat, hands...; below TOUCH_HEIGHT): sitting,
    sitting up, or leaning from the seat onto the feet. The support is the hull of the
    touching geoms' contact points (each geom's lowest point, and for a lying capsule both
    ends of its bottom line), seat, feet and hands together. This generalises
    :func:`com_margins` to every contact: with the COM behind the hull, gravity rolls the
    body back whatever the joints do (a hip that lifts the torso lifts the legs instead,
    a unilateral contact cannot pull). Negative: the pose cannot be held statically.
    """
    model = model or g1.load_model(copy=False)
    cfg = g1.robot_cfg()
    coll = _geom_ids(model, cfg.collision_geoms)
    back = _geom_ids(model, "^(torso|head)_collision$")
    feet = np.concatenate(
        [_geom_ids(model, cfg.left_foot_geoms), _geom_ids(model, cfg.right_foot_geoms)]
    )
    rest = np.setdiff1d(coll, np.concatenate([back, feet]))
    caps = model.geom_type[coll] == mujoco.mjtGeom.mjGEOM_CAPSULE
    data = mujoco.MjData(model)
    out = np.full(len(qpos), np.nan)
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        if lowest_points(model, data, back)[:, 2].min() <= BACK_OFF:
            continue
        if lowest_points(model, data, rest)[:, 2].min() >= TOUCH_HEIGHT:
            continue
        mujoco.mj_comPos(model, data)
        low = lowest_points(model, data, coll)
        ends = _capsule_ends(model, data, coll[caps])
        ends[:, 2] -= np.tile(model.geom_size[coll[caps], 0], 2)
        pts = np.concatenate([low, ends])
        pts = pts[pts[:, 2] < TOUCH_HEIGHT, :2]
        out[t] = _hull_margin(data.subtree_com[0, :2], pts)
    return out


def _hull_margin(point_xy: np.ndarray, pts: np.ndarray) -> float:
    """Return :func:`support_margin` of a point, for a support that may be a line or a point."""
    try:
        return support_margin(point_xy, pts)
    except QhullError:  # degenerate (collinear) support: distance to the segment, negated
        centred = pts - pts.mean(axis=0)
        axis = np.linalg.svd(centred, full_matrices=False)[2][0]  # the line's direction
        along = centred @ axis
        a, b = pts[np.argmin(along)], pts[np.argmax(along)]
        d = b - a
        s = np.clip(np.dot(point_xy - a, d) / max(np.dot(d, d), 1e-12), 0.0, 1.0)
        return -float(np.linalg.norm(point_xy - (a + s * d)))


def zmp_inverse_dynamics(
    qpos: np.ndarray, fps: float, model: mujoco.MjModel, data: mujoco.MjData | None = None
) -> np.ndarray:
    """Return the (T, 2) zero-moment point a clip asks of the floor (MuJoCo inverse dynamics).

    Gravity, accelerations and angular momentum of the whole body are included. Velocities
    and accelerations are central differences of ``qpos`` (T, nq) at ``fps``.
    ``mj_inverse`` gives the wrench the free root needs, which only contacts can supply: a
    force F (world) and a torque (root body frame) at the root. The ZMP is the floor point
    about which that wrench has no horizontal moment. Where it leaves the support, the feet
    cannot produce the motion however well the joints track it.
    """
    data = data or mujoco.MjData(model)
    t, dt = len(qpos), 1.0 / fps
    fwd = np.zeros((t, model.nv))
    for i in range(t - 1):
        mujoco.mj_differentiatePos(model, fwd[i], dt, qpos[i], qpos[i + 1])
    vel = fwd.copy()
    if t > 2:
        vel[1:-1] = 0.5 * (fwd[:-2] + fwd[1:-1])
    vel[-1] = fwd[-2] if t > 1 else 0.0
    acc = np.gradient(vel, dt, axis=0) if t > 1 else np.zeros_like(vel)
    out = np.zeros((t, 2))
    for i in range(t):
        data.qpos[:], data.qvel[:], data.qacc[:] = qpos[i], vel[i], acc[i]
        mujoco.mj_inverse(model, data)
        force = data.qfrc_inverse[:3]
        torque = data.xmat[1].reshape(3, 3) @ data.qfrc_inverse[3:6]
        r = data.xpos[1]
        out[i, 0] = r[0] - (torque[1] + r[2] * force[0]) / force[2]
        out[i, 1] = r[1] - (r[2] * force[1] - torque[0]) / force[2]
    return out


def zmp_margins(geom: ClipGeometry, fps: float) -> np.ndarray:
    """Return (T,) ZMP support margins in standing frames (feet alone carry the body), m.

    Standing as in :func:`com_margins`; NaN elsewhere. The ZMP is ``geom.zmp``
    (:func:`zmp_inverse_dynamics`). Negative: the motion asks the feet for a moment they
    cannot give, however well the joints track it.
    """
    contact = geom.foot_lowest_z < CONTACT_HEIGHT
    standing = contact.any(axis=1) & (geom.nonfoot_lowest_z > 0.02)
    zmp = geom.zmp
    out = np.full(len(contact), np.nan)
    for t in np.flatnonzero(standing):
        pts = geom.foot_points_xy[t, contact[t]].reshape(-1, 2)
        out[t] = support_margin(zmp[t], pts, geom.foot_radius)
    return out


@dataclass(frozen=True)
class SkillQuality:
    """Kinematic-quality figures of one clip (lengths in cm, angles in rad)."""

    name: str
    duration_s: float
    max_foot_slide_cm: float
    """Largest horizontal foot drift during a contact phase (lowest point < 1 cm)."""
    max_foot_penetration_cm: float
    """Deepest foot geom below the floor."""
    max_body_penetration_cm: float
    """Deepest robot collision geom below the floor."""
    max_floor_gap_cm: float
    """Largest height of the lowest robot geom above the floor (0 = always touching)."""
    max_joint_limit_excess_rad: float
    max_joint_accel_rad_s2: float
    min_com_margin_cm: float
    """Smallest COM distance inside the support over static standing frames (NaN if none)."""
    static_frames: int
    min_standing_com_margin_cm: float
    """Smallest COM margin over all standing frames, moving or not (negative: COM outside)."""
    min_zmp_margin_cm: float
    """Smallest ZMP margin (inverse dynamics) over standing frames (negative: tips over)."""
    min_seated_support_margin_cm: float
    """Smallest whole-body COM margin over all floor contacts while the back is off the floor
    and something besides the feet touches (:func:`seated_support_margins`; NaN if never)."""
    start_pose_dist: float
    """pose_distance of the first frame to the default standing pose."""
    end_pose_dist: float
    """pose_distance of the last frame to the default standing pose."""

    def as_dict(self) -> dict:
        """Return the figures as a plain dict (for JSON)."""
        return asdict(self)


def skill_quality(clip: MotionClip, model: mujoco.MjModel | None = None) -> SkillQuality:
    """Compute the kinematic-quality figures of a clip on the G1 model."""
    model = model or g1.load_model(copy=False)
    geom = clip_geometry(clip, model)
    contact = geom.foot_lowest_z < CONTACT_HEIGHT
    margins = com_margins(geom, clip.fps)
    static = ~np.isnan(margins)
    standing = com_margins(geom, clip.fps, max_speed=np.inf)
    ref, qpos = g1.default_qpos(), clip.qpos()
    seated = seated_support_margins(qpos, model)
    return SkillQuality(
        name=clip.name,
        duration_s=clip.duration,
        max_foot_slide_cm=100 * max_foot_slide(geom.foot_xy, contact),
        max_foot_penetration_cm=100 * max(0.0, -float(geom.foot_lowest_z.min())),
        max_body_penetration_cm=100 * max(0.0, -float(geom.lowest_z.min())),
        max_floor_gap_cm=100 * max(0.0, float(geom.lowest_z.max())),
        max_joint_limit_excess_rad=joint_limit_excess(clip.joint_pos, model),
        max_joint_accel_rad_s2=max_joint_accel(clip.joint_pos, clip.fps),
        min_com_margin_cm=100 * float(np.min(margins[static])) if static.any() else float("nan"),
        static_frames=int(static.sum()),
        min_standing_com_margin_cm=100 * float(np.nanmin(standing)),
        min_zmp_margin_cm=100 * float(np.nanmin(zmp_margins(geom, clip.fps))),
        min_seated_support_margin_cm=(
            100 * float(np.nanmin(seated)) if (~np.isnan(seated)).any() else float("nan")
        ),
        start_pose_dist=pose_distance(qpos[0], ref),
        end_pose_dist=pose_distance(qpos[-1], ref),
    )
