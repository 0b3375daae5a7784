"""ReferenceFrame and FrameTable: batched tracking targets (layer: reference).

A ``FrameTable`` flattens every frame of a motion library into arrays indexed by a global
frame id (skill ``s`` occupies ``[skill_start[s], skill_start[s] + skill_len[s])``). A
``ReferenceFrame`` is one row per env gathered from it. Only the tracked keypoints are kept:
the robot config's tracked bodies plus the head site (for the VR 3-point reward), in that
order. Quaternions are wxyz; ``_w`` is world frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from switch_app.graph.features import yaw_from_quat_wxyz
from switch_app.motion.library import MotionLibrary
from switch_app.robot.g1 import RobotCfg, robot_cfg


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` for (..., 3) vectors, broadcasting, bit for bit the same.

    ``np.cross`` moves axes and allocates per call: 50-90 us on one env's 14 keypoints,
    where it was 40 % of an evaluation trial's time (session 34 profile), and 10x slower
    than this on 4096 envs.
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4) wxyz."""
    w, xyz = q[..., :1], q[..., 1:]
    t = 2.0 * cross3(xyz, v)
    return v + w * t + cross3(xyz, t)


def keypoint_names(cfg: RobotCfg | None = None) -> tuple[str, ...]:
    """Return the tracked keypoints: tracked bodies then the head site."""
    cfg = cfg or robot_cfg()
    return (*cfg.tracked_bodies, cfg.head_site["name"])


@dataclass(frozen=True, eq=False)
class ReferenceFrame:
    """Per-env reference targets; N envs, K keypoints (tracked bodies + head)."""

    joint_pos: np.ndarray
    """(N, 29) rad."""
    joint_vel: np.ndarray
    """(N, 29) rad/s."""
    root_pos_w: np.ndarray
    """(N, 3) m."""
    root_quat_w: np.ndarray
    """(N, 4) wxyz."""
    body_pos_w: np.ndarray
    """(N, K, 3) m."""
    body_quat_w: np.ndarray
    """(N, K, 4) wxyz (the head shares the torso's)."""
    body_lin_vel_w: np.ndarray
    """(N, K, 3) m/s."""
    body_ang_vel_w: np.ndarray
    """(N, K, 3) rad/s."""
    contact: np.ndarray
    """(N, 2) bool reference foot contacts (left, right)."""
    com_pos_w: np.ndarray
    """(N, 3) whole-body centre of mass, m."""
    com_lin_vel_w: np.ndarray
    """(N, 3) centre-of-mass velocity, m/s."""
    frame: np.ndarray
    """(N,) int global frame id of the target (a buffer node: its first non-buffer successor)."""
    kappa: np.ndarray
    """(N,) int steps left to the end of the buffer segment; 0 when not in a buffer."""
    skill: np.ndarray
    """(N,) int skill index of the target frame."""


class FrameTable:
    """All frames of a library as flat float32 arrays, gathered by global frame id."""

    def __init__(self, library: MotionLibrary, cfg: RobotCfg | None = None):
        cfg = cfg or robot_cfg()
        self.library = library
        self.keypoints = keypoint_names(cfg)
        clips = library.clips
        self.skill_len = np.array([c.num_frames for c in clips], dtype=np.int64)
        self.skill_start = np.concatenate([[0], np.cumsum(self.skill_len)[:-1]]).astype(np.int64)
        self.num_frames = int(self.skill_len.sum())
        self.skill_of = np.repeat(np.arange(len(clips)), self.skill_len)
        bodies = list(cfg.tracked_bodies)
        head = cfg.head_site
        parts: dict[str, list[np.ndarray]] = {k: [] for k in _FIELDS}
        for c in clips:
            idx = [c.body_index(b) for b in bodies]
            hb = c.body_index(head["body"])
            off = quat_rotate(c.body_quat_w[:, hb], np.broadcast_to(head["pos"], (c.num_frames, 3)))
            pos = np.concatenate([c.body_pos_w[:, idx], (c.body_pos_w[:, hb] + off)[:, None]], 1)
            # Head velocity: the torso's angular velocity; linear from omega x r.
            w_h = c.body_ang_vel_w[:, hb]
            lin_h = c.body_lin_vel_w[:, hb] + cross3(w_h, off)
            parts["joint_pos"].append(c.joint_pos)
            parts["joint_vel"].append(c.joint_vel)
            parts["root_pos_w"].append(c.root_pos_w)
            parts["root_quat_w"].append(c.root_quat_w)
            parts["body_pos_w"].append(pos)
            parts["body_quat_w"].append(
                np.concatenate([c.body_quat_w[:, idx], c.body_quat_w[:, hb][:, None]], 1)
            )
            parts["body_lin_vel_w"].append(
                np.concatenate([c.body_lin_vel_w[:, idx], lin_h[:, None]], 1)
            )
            parts["body_ang_vel_w"].append(
                np.concatenate([c.body_ang_vel_w[:, idx], w_h[:, None]], 1)
            )
            parts["contact"].append(c.contact)
            com = centre_of_mass(c.qpos())
            parts["com_pos_w"].append(com)
            parts["com_lin_vel_w"].append(np.gradient(com, 1.0 / c.fps, axis=0))
        for k, v in parts.items():
            a = np.concatenate(v, axis=0)
            setattr(self, k, a if k == "contact" else a.astype(np.float32))

    def frame_id(self, skill: int, index: int) -> int:
        """Return the global frame id of frame ``index`` of skill ``skill``."""
        return int(self.skill_start[skill] + index)

    def gather(self, frame: np.ndarray, kappa: np.ndarray | None = None) -> ReferenceFrame:
        """Return the ReferenceFrame for global frame ids (N,)."""
        frame = np.asarray(frame, dtype=np.int64)
        kw = {k: getattr(self, k)[frame] for k in _FIELDS}
        kappa = np.zeros(len(frame), np.int64) if kappa is None else np.asarray(kappa, np.int64)
        return ReferenceFrame(frame=frame, kappa=kappa, skill=self.skill_of[frame], **kw)


_FIELDS = (
    "joint_pos",
    "joint_vel",
    "root_pos_w",
    "root_quat_w",
    "body_pos_w",
    "body_quat_w",
    "body_lin_vel_w",
    "body_ang_vel_w",
    "contact",
    "com_pos_w",
    "com_lin_vel_w",
)


def centre_of_mass(qpos: np.ndarray) -> np.ndarray:
    """Return the whole-body centre of mass (T, 3) of qpos frames (T, 36), by MuJoCo FK."""
    import mujoco

    from switch_app.robot import g1

    model = g1.load_model(copy=False)
    data = mujoco.MjData(model)
    out = np.zeros((len(qpos), 3))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        out[i] = data.subtree_com[1]
    return out


def yaw_of(q: np.ndarray) -> np.ndarray:
    """Heading angle (...,) of wxyz quaternions (..., 4): the yaw of the rotated x axis."""
    return yaw_from_quat_wxyz(q)  # one formula for graph features, references and the app


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) wxyz of pure rotations by ``yaw`` about world z."""
    h = 0.5 * np.asarray(yaw)
    return np.stack([np.cos(h), np.zeros_like(h), np.zeros_like(h), np.sin(h)], axis=-1)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of wxyz quaternions (..., 4)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse for unit) of wxyz quaternions."""
    return q * np.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def apply_planar(ref: ReferenceFrame, yaw: np.ndarray, xy: np.ndarray) -> ReferenceFrame:
    """Return ``ref`` moved by a per-env yaw rotation (N,) about z then an xy shift (N, 2)."""
    qy = yaw_quat(yaw).astype(ref.root_pos_w.dtype)  # (N, 4)
    shift = np.concatenate([xy, np.zeros((len(xy), 1))], axis=1).astype(ref.root_pos_w.dtype)
    qk = qy[:, None]
    return ReferenceFrame(
        joint_pos=ref.joint_pos,
        joint_vel=ref.joint_vel,
        root_pos_w=quat_rotate(qy, ref.root_pos_w) + shift,
        root_quat_w=quat_mul(qy, ref.root_quat_w),
        body_pos_w=quat_rotate(qk, ref.body_pos_w) + shift[:, None],
        body_quat_w=quat_mul(np.broadcast_to(qk, ref.body_quat_w.shape), ref.body_quat_w),
        body_lin_vel_w=quat_rotate(qk, ref.body_lin_vel_w),
        body_ang_vel_w=quat_rotate(qk, ref.body_ang_vel_w),
        contact=ref.contact,
        com_pos_w=quat_rotate(qy, ref.com_pos_w) + shift,
        com_lin_vel_w=quat_rotate(qy, ref.com_lin_vel_w),
        frame=ref.frame,
        kappa=ref.kappa,
        skill=ref.skill,
    )
