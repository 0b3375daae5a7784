"""Keyframe timelines solved into G1 motion by per-frame IK (layer: motion).

A :class:`Timeline` holds named *channels*, each a list of (time, value) keys. Between keys
a channel follows a minimum-jerk profile, so velocity and acceleration are zero at every key
and bounded in between; a *via* key (``Timeline.pass_through``) is passed in motion instead.
:func:`solve_timeline` samples the channels at the clip rate and solves one IK problem per
frame, warm-started from the previous frame. The channels (and
the IK task each one feeds) are:

- ``joints`` (29,) posture targets, ``w_post`` (3,) their weights for legs, waist, arms;
- ``pelvis`` (6,) x y z roll pitch yaw, ``w_pelvis`` (6,) weights on x y z and on the
  rotation about world x y z;
- ``lfoot``/``rfoot`` (6,) ankle-body position and rotation vector from the default
  stance's orientation, ``w_lfoot``/``w_rfoot`` (2,) position and orientation weights;
- ``com`` (2,) horizontal COM target, ``w_com`` (1,);
- ``floor`` (len(FLOOR_GROUPS),) weights pinning a geom group's lowest point to z = 0.

Every frame also keeps all collision geoms above the floor (a one-sided task).
"""

from __future__ import annotations

import dataclasses
import functools
import re
from dataclasses import dataclass

import mujoco
import numpy as np

from switch_app.motion import ik
from switch_app.motion.clip import MotionClip
from switch_app.motion.kinematics import clip_from_qpos
from switch_app.robot import g1

FLOOR_GROUPS = ("seat", "back", "lfoot", "rfoot")
"""Geom groups whose lowest point a ``floor`` weight can pin to z = 0, in channel order."""
FEET = ("left_ankle_roll_link", "right_ankle_roll_link")
POSTURE_W = np.array([0.05, 3.0, 3.0])
"""Default posture weights (legs, waist, arms), 1/rad: legs follow their tasks, the upper
body follows its keyframes."""
PLANTED_W = 100.0
"""Default foot position and orientation weight: a planted foot does not move."""
COM_W = 30.0
"""Default weight of the horizontal COM task, 1/m."""
CLEARANCE_W = 300.0
"""Weight of the no-penetration task on every collision geom, 1/m."""
MIN_KNEE = 0.15
"""Smallest knee angle the IK may use, rad: keeps the legs off the straight-knee singularity,
where a stretched leg cannot tell which way to bend back."""
CONTACT_HEIGHT = 0.015
"""A foot whose lowest collision point is below this height is labelled in contact, m."""


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Return the minimum-jerk blend 10 t^3 - 15 t^4 + 6 t^5 of ``tau`` clipped to [0, 1]."""
    t = np.clip(tau, 0.0, 1.0)
    return t**3 * (10.0 - 15.0 * t + 6.0 * t * t)


def rot_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Return the (3, 3) rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    (cr, cp, cy), (sr, sp, sy) = np.cos([roll, pitch, yaw]), np.sin([roll, pitch, yaw])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


class Timeline:
    """Mutable builder of channel keys; ``cursor`` is the time the next ``move`` starts at."""

    def __init__(self, initial: dict[str, np.ndarray], q_probe: np.ndarray | None = None):
        self.keys: dict[str, list[tuple[float, np.ndarray]]] = {
            k: [(0.0, np.array(v, dtype=float))] for k, v in initial.items()
        }
        self.cursor = 0.0
        self.via: dict[str, set[float]] = {}
        """Per channel, the times of its via keys (see ``pass_through``)."""
        self.q_probe = g1.default_qpos() if q_probe is None else np.array(q_probe, dtype=float)
        """Last probed pose; the next probe starts from it, as the per-frame IK will."""

    def value(self, channel: str) -> np.ndarray:
        """Return a copy of the channel's last key value."""
        return self.keys[channel][-1][1].copy()

    def move(
        self, duration: float, delay: float = 0.0, advance: bool = True, **channels: np.ndarray
    ) -> Timeline:
        """Blend channels to new values over ``duration`` s, starting ``delay`` s after the cursor.

        With ``advance`` the cursor moves to the end of the blend; without it, the next move
        starts at the same cursor (use it to run channels side by side).
        """
        t0 = self.cursor + delay
        t1 = t0 + duration
        for name, v in channels.items():
            keys = self.keys[name]
            if keys[-1][0] > t0 + 1e-9:
                raise ValueError(f"channel '{name}': key at {keys[-1][0]} s after move start {t0}")
            if keys[-1][0] < t0:
                keys.append((t0, keys[-1][1]))
            keys.append((t1, np.array(v, dtype=float).reshape(keys[0][1].shape)))
        if advance:
            self.cursor = t1
        return self

    def wait(self, duration: float) -> Timeline:
        """Hold every channel for ``duration`` seconds."""
        self.cursor += duration
        return self

    def retarget(self, channel: str, value: np.ndarray) -> None:
        """Replace the value of a channel's last key (e.g. with a probed, consistent pose)."""
        t, old = self.keys[channel][-1]
        self.keys[channel][-1] = (t, np.array(value, dtype=float).reshape(old.shape))

    def pass_through(self, time: float, *channels: str) -> None:
        """Make the channels' keys at ``time`` via points, passed in motion rather than at rest.

        Every plain key is a rest point of the minimum-jerk profile (zero velocity). A via
        key is not: the channel reaches its value exactly at its time, moving at the
        Catmull-Rom velocity (next key's value minus the previous one's, over their time
        span), with zero acceleration, so velocity and acceleration stay continuous. The
        first and last keys of a channel cannot be via keys.
        """
        for name in channels:
            keys = self.keys[name]
            inner = [i for i, (t, _) in enumerate(keys[1:-1], 1) if abs(t - time) < 1e-9]
            if not inner:
                raise ValueError(f"channel '{name}': no inner key at {time} s to pass through")
            self.via.setdefault(name, set()).update(keys[i][0] for i in inner)

    def probe(self, channels: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """Solve the static IK of the last key values (or ``channels``); return the qpos."""
        self.q_probe = probe(self.last() if channels is None else channels, self.q_probe)
        return self.q_probe.copy()

    def last(self) -> dict[str, np.ndarray]:
        """Return every channel's last key value."""
        return {k: self.value(k) for k in self.keys}

    @property
    def duration(self) -> float:
        """Time of the last key or the cursor, whichever is later, s."""
        return max(self.cursor, max(k[-1][0] for k in self.keys.values()))

    def sample(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """Return each channel sampled at ``times`` (T,) as a (T, dim) array."""
        return {
            name: _sample_keys(keys, times, self.via.get(name, set()))
            for name, keys in self.keys.items()
        }


def _sample_keys(
    keys: list[tuple[float, np.ndarray]], times: np.ndarray, via: set[float] = frozenset()
) -> np.ndarray:
    """Interpolate (time, value) keys at ``times``, passing ``via`` key times in motion.

    Quintic Hermite segments with zero acceleration at every key: zero velocity at plain
    keys (the minimum-jerk blend) and the Catmull-Rom velocity (next minus previous value,
    over their time span) at via keys (see ``Timeline.pass_through``).
    """
    kt = np.array([k[0] for k in keys])
    kv = np.stack([k[1].reshape(-1) for k in keys])  # (K, dim)
    vel = np.zeros_like(kv)
    for i in range(1, len(keys) - 1):
        if any(abs(kt[i] - t) < 1e-9 for t in via):
            vel[i] = (kv[i + 1] - kv[i - 1]) / (kt[i + 1] - kt[i - 1])
    out = np.tile(kv[-1], (len(times), 1))
    for i in range(len(keys) - 1):
        span = kt[i + 1] - kt[i]
        sel = (times >= kt[i]) & (times < kt[i + 1])
        if span <= 0 or not sel.any():
            continue
        s = ((times[sel] - kt[i]) / span)[:, None]
        blend = min_jerk(s)
        h0 = s - 6 * s**3 + 8 * s**4 - 3 * s**5  # unit start velocity, zero at the end
        h1 = -4 * s**3 + 7 * s**4 - 3 * s**5  # unit end velocity
        out[sel] = kv[i] + blend * (kv[i + 1] - kv[i]) + span * (h0 * vel[i] + h1 * vel[i + 1])
    out[times < kt[0]] = kv[0]
    return out


@dataclass(frozen=True)
class Rig:
    """Model facts that turn channel values into IK tasks."""

    model: mujoco.MjModel
    foot_rest_rot: tuple[np.ndarray, np.ndarray]
    """(3, 3) world rotations of the left/right foot bodies in the default stance."""
    floor_groups: dict[str, tuple[int, ...]]
    """Geom ids per ``FLOOR_GROUPS`` name."""
    collision_geoms: tuple[int, ...]
    """All robot collision geoms (spheres and capsules)."""
    joint_range: np.ndarray
    """(29, 2) joint limits the IK uses: the model's, knees kept above MIN_KNEE."""


def _geoms_matching(model: mujoco.MjModel, pattern: str) -> tuple[int, ...]:
    """Return ids of geoms whose name matches a regex."""
    rx = re.compile(pattern)
    names = [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or "" for i in range(model.ngeom)
    ]
    return tuple(i for i, n in enumerate(names) if rx.search(n))


@functools.cache
def rig() -> Rig:
    """Return the G1 rig (cached)."""
    model = g1.load_model(copy=False)
    cfg = g1.robot_cfg()
    data = mujoco.MjData(model)
    data.qpos[:] = g1.default_qpos()
    mujoco.mj_kinematics(model, data)
    rest = tuple(data.xmat[model.body(f).id].reshape(3, 3).copy() for f in FEET)
    groups = {
        "seat": _geoms_matching(model, "^(pelvis|(left|right)_(hip|thigh))_collision$"),
        "back": _geoms_matching(model, "^(torso|head)_collision$"),
        "lfoot": _geoms_matching(model, cfg.left_foot_geoms),
        "rfoot": _geoms_matching(model, cfg.right_foot_geoms),
    }
    coll = _geoms_matching(model, cfg.collision_geoms)
    rng = model.jnt_range[1:].copy()
    for name in ("left_knee_joint", "right_knee_joint"):
        rng[cfg.joint_names.index(name), 0] = MIN_KNEE
    return Rig(
        model=model, foot_rest_rot=rest, floor_groups=groups, collision_geoms=coll, joint_range=rng
    )


def standing_channels() -> dict[str, np.ndarray]:
    """Return every channel's value for the default standing pose (the usual first key)."""
    r = rig()
    model, data = r.model, mujoco.MjData(r.model)
    data.qpos[:] = g1.default_qpos()
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    feet = [data.xpos[model.body(f).id] for f in FEET]
    return {
        "joints": g1.robot_cfg().default_joint_pos.copy(),
        "w_post": POSTURE_W.copy(),
        "pelvis": np.array([*data.xpos[1], 0.0, 0.0, 0.0]),
        # Standing, the COM task places the pelvis horizontally.
        "w_pelvis": np.array([0.0, 0.0, 3.0, 3.0, 3.0, 3.0]),
        "lfoot": np.array([*feet[0], 0.0, 0.0, 0.0]),
        "rfoot": np.array([*feet[1], 0.0, 0.0, 0.0]),
        "w_lfoot": np.array([PLANTED_W, PLANTED_W]),
        "w_rfoot": np.array([PLANTED_W, PLANTED_W]),
        "com": data.subtree_com[0, :2].copy(),
        "w_com": np.array([COM_W]),
        "floor": np.zeros(len(FLOOR_GROUPS)),
    }


def frame_tasks(r: Rig, ch: dict[str, np.ndarray]) -> list[ik.Task]:
    """Return the IK tasks for one frame's channel values (1-D arrays)."""
    p, wp = ch["pelvis"], ch["w_pelvis"]
    tasks: list[ik.Task] = [
        ik.FrameTask(
            "pelvis", pos_w=p[:3], pos_weight=wp[:3], rot_w=rot_rpy(*p[3:]), rot_weight=wp[3:]
        ),
        ik.ClearanceTask(r.collision_geoms, weight=CLEARANCE_W),
    ]
    for i, side in enumerate("lr"):
        f, w = ch[f"{side}foot"], ch[f"w_{side}foot"]
        if w.max() > 0:
            rot = rotvec_to_mat(f[3:]) @ r.foot_rest_rot[i]
            tasks.append(
                ik.FrameTask(FEET[i], pos_w=f[:3], pos_weight=w[0], rot_w=rot, rot_weight=w[1])
            )
    wc = float(ch["w_com"][0])
    if wc > 0:
        tasks.append(ik.ComTask(np.array([*ch["com"], 0.0]), weight=np.array([wc, wc, 0.0])))
    for name, w in zip(FLOOR_GROUPS, ch["floor"], strict=True):
        if w > 0:
            tasks.append(ik.FloorTask(r.floor_groups[name], weight=float(w)))
    return tasks


def _posture_weight(w_post: np.ndarray) -> np.ndarray:
    """Expand (legs, waist, arms) weights to the (29,) joints."""
    return np.concatenate([np.full(12, w_post[0]), np.full(3, w_post[1]), np.full(14, w_post[2])])


def solve_timeline(tl: Timeline, fps: float = 50.0, q_init: np.ndarray | None = None) -> np.ndarray:
    """Solve the timeline frame by frame; return (T, 36) qpos at ``fps``."""
    r = rig()
    data = mujoco.MjData(r.model)
    n = int(round(tl.duration * fps)) + 1
    ch = tl.sample(np.arange(n) / fps)
    q = g1.default_qpos() if q_init is None else np.array(q_init, dtype=float)
    out = np.zeros((n, r.model.nq))
    for t in range(n):
        frame = {k: v[t] for k, v in ch.items()}
        cfg = ik.IkCfg(max_iters=60 if t == 0 else 20, tol=1e-6)
        q = ik.solve_ik(
            r.model,
            data,
            q,
            frame_tasks(r, frame),
            posture=frame["joints"],
            posture_weight=_posture_weight(frame["w_post"]),
            joint_range=r.joint_range,
            cfg=cfg,
        )
        out[t] = q
    return out


def probe(channels: dict[str, np.ndarray], q_init: np.ndarray | None = None) -> np.ndarray:
    """Solve the static IK of one set of channel values; return the (36,) qpos."""
    r = rig()
    q = g1.default_qpos() if q_init is None else q_init
    return ik.solve_ik(
        r.model,
        mujoco.MjData(r.model),
        q,
        frame_tasks(r, channels),
        posture=channels["joints"],
        posture_weight=_posture_weight(channels["w_post"]),
        joint_range=r.joint_range,
        cfg=ik.IkCfg(max_iters=200, tol=1e-9),
    )


def pelvis_pose(qpos: np.ndarray) -> np.ndarray:
    """Return the (6,) ``pelvis`` channel value (x y z roll pitch yaw) of a qpos."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, qpos[3:7])
    m = mat.reshape(3, 3)
    # Inverse of rot_rpy: R = Rz(yaw) Ry(pitch) Rx(roll).
    pitch = np.arcsin(-np.clip(m[2, 0], -1.0, 1.0))
    roll, yaw = np.arctan2(m[2, 1], m[2, 2]), np.arctan2(m[1, 0], m[0, 0])
    return np.array([*qpos[:3], roll, pitch, yaw])


def rotvec_to_mat(rotvec: np.ndarray) -> np.ndarray:
    """Return the (3, 3) rotation of a rotation vector (axis * angle, rad)."""
    quat, angle = np.zeros(4), float(np.linalg.norm(rotvec))
    axis = rotvec / angle if angle > 1e-12 else np.array([0.0, 0.0, 1.0])
    mujoco.mju_axisAngle2Quat(quat, axis, angle)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


def mat_to_rotvec(mat: np.ndarray) -> np.ndarray:
    """Return the rotation vector of a (3, 3) rotation."""
    quat, vec = np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat).reshape(9))
    mujoco.mju_quat2Vel(vec, quat, 1.0)
    return vec


def foot_poses(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the (6,) ``lfoot``/``rfoot`` channel values of a qpos."""
    r = rig()
    data = mujoco.MjData(r.model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(r.model, data)
    out = []
    for i, name in enumerate(FEET):
        b = r.model.body(name).id
        rel = data.xmat[b].reshape(3, 3) @ r.foot_rest_rot[i].T
        out.append(np.array([*data.xpos[b], *mat_to_rotvec(rel)]))
    return out[0], out[1]


def foot_contacts(qpos: np.ndarray, height: float = CONTACT_HEIGHT) -> np.ndarray:
    """Return (T, 2) bool: the lowest collision point of the left/right foot is below ``height``."""
    r = rig()
    data = mujoco.MjData(r.model)
    out = np.zeros((len(qpos), 2), dtype=bool)
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(r.model, data)
        for i, g in enumerate(("lfoot", "rfoot")):
            z = ik.lowest_points(r.model, data, np.array(r.floor_groups[g]))[:, 2]
            out[t, i] = z.min() < height
    return out


def clip_from_timeline(
    name: str,
    tl: Timeline,
    fps: float = 50.0,
    tags: tuple[str, ...] = (),
    q_init: np.ndarray | None = None,
) -> MotionClip:
    """Solve a timeline (warm-started at ``q_init``) into a clip with geometric foot contacts.

    The contact labels replace ``clip_from_qpos``'s height-and-speed ones: a foot is in
    contact when its lowest collision point is within CONTACT_HEIGHT of the floor.
    """
    qpos = solve_timeline(tl, fps, q_init)
    clip = clip_from_qpos(
        name, fps, qpos[:, :3], qpos[:, 3:7], qpos[:, 7:], model=rig().model, tags=tuple(tags)
    )
    clip = dataclasses.replace(clip, contact=foot_contacts(qpos))
    clip.validate(name)
    return clip
