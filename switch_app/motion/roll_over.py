"""roll_over: from lying face down onto the back, recorded from the G1 in MuJoCo (layer: motion).

A quarter of the falls a 500 N push causes land face down (TRAINING.md, session 19), and
get_up starts on the back. roll_over takes the body from face down to get_up's first frame.

Authored kinematically, a roll is hard to make physical: a root turned on a schedule is one
PD cannot follow (it rolls ~13 deg and falls back), and a resting quasi-static roll floats
on one hand. So the frames are what the robot itself does: the G1 lies face down in MuJoCo
(``prone_qpos``: get_up's first pose turned over about the world x axis) and follows a
keyed joint program under its own PD gains (``ROLL_OVER_KEYS``: prop the right side on the
right arm and knee, twist the waist and swing the right arm and leg over, fall onto the
back, stretch out as get_up lies). The recording is smoothed, turned and shifted on the
floor so its last frame lies where get_up's first does, blended over its last second onto
that frame exactly and lifted where a frame sinks into the floor: the graph
joins them with a zero-cost hop. Each frame is one the robot reached, so the zero action
follows it; the policy learns to do it from the fallen states placed on its first frames.

The rollout is deterministic for a given mujoco build (the library cache key includes its
version).
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.ndimage import gaussian_filter1d, maximum_filter1d
from scipy.spatial.transform import Rotation, Slerp

from switch_app.motion.clip import MotionClip
from switch_app.motion.keyframes import min_jerk
from switch_app.motion.kinematics import (
    clip_from_qpos,
    continuous_quats,
    long_axis_yaw,
    wxyz_to_xyzw,
    xyzw_to_wxyz,
)
from switch_app.robot import g1

SIM_DT = 0.01
"""Physics step of the recording, s (the training env's)."""
SETTLE_S = 1.0
"""Time the body is left to settle face down before the recording starts, s."""
DROP_HEIGHT = 0.12
"""Root height the prone body is dropped from onto the floor, m."""
SMOOTHING = 3.0
"""Gaussian sigma of the recording's smoothing, frames."""
BLEND_S = 1.0
"""Duration of the closing blend onto get_up's first frame, s."""
HOLD_S = 1.5
"""Time the body lies still, arms down, before it props itself up, s. A robot damped after a
face-down fall is nearest (in the graph's distance) to this pose; without the hold the
scheduler entered it at the prop's first frame, the reference moved on at once and the robot,
not yet following, was e-stopped 12-16 times per front landing (session 21)."""
ARMS_DOWN = {"left_shoulder_roll": 0.2, "right_shoulder_roll": -0.2, "left_elbow": 0.3}
"""The lying pose's arm change: arms along the body, elbows nearly straight."""
ROLL_OVER_KEYS: tuple[tuple[float, dict[str, float]], ...] = (
    (1.0, {**ARMS_DOWN, "right_elbow": 0.3}),
    (HOLD_S, {}),  # lie still: where the scheduler enters a damped robot that lies face down
    # Prop the right side: right knee drawn up under the hip, right hand under the shoulder.
    (1.5, {"right_hip_pitch": -1.2, "right_knee": 1.6, "right_hip_roll": -0.3,
           "right_shoulder_pitch": -0.8, "right_shoulder_roll": -0.6, "right_elbow": 0.8}),
    # Push up on the right arm, twist the waist back, the right knee out.
    (1.0, {"right_shoulder_pitch": 0.3, "right_elbow": 0.0, "right_shoulder_roll": -0.3,
           "waist_roll": 0.4, "waist_yaw": 0.8, "right_hip_roll": 0.3}),
    # Over: the waist twists on, the right arm and leg swing across; the body falls back.
    (1.0, {"right_hip_pitch": -1.0, "right_hip_roll": 0.5, "right_knee": 1.0, "waist_yaw": 2.0,
           "right_shoulder_roll": 0.5, "right_shoulder_pitch": -1.2, "left_shoulder_roll": 0.2}),
    (1.0, {}),
)  # fmt: skip
"""(duration s, joint targets changed from the previous key) in order; min-jerk in between.
Joint names without ``_joint``. After the last key the targets move to get_up's first pose
(``STRETCH_S``)."""
STRETCH_S = 2.0
"""Time the targets take from the last key to get_up's first pose, s."""


def _turn_x(quat_wxyz: np.ndarray, angle: float) -> np.ndarray:
    """Rotate a root orientation about the world x axis (wxyz in, wxyz out)."""
    r = Rotation.from_rotvec([angle, 0.0, 0.0]) * Rotation.from_quat(wxyz_to_xyzw(quat_wxyz))
    return xyzw_to_wxyz(r.as_quat())


def prone_qpos(lying_up: np.ndarray) -> np.ndarray:
    """Return get_up's first qpos (36,) turned face down about the world x axis, raised."""
    q = np.array(lying_up, dtype=np.float64)
    q[3:7] = _turn_x(q[3:7], np.pi)
    q[2] = DROP_HEIGHT
    return q


def joint_program(start: np.ndarray, end: np.ndarray, fps: float) -> np.ndarray:
    """Return the (T, 29) PD targets per frame: ``ROLL_OVER_KEYS`` from ``start``, then ``end``."""
    index = {n.removesuffix("_joint"): i for i, n in enumerate(g1.robot_cfg().joint_names)}
    keys, pose = [], np.array(start, dtype=np.float64)
    for duration, changes in ROLL_OVER_KEYS:
        pose = pose.copy()
        for name, value in changes.items():
            pose[index[name]] = value
        keys.append((duration, pose))
    keys.append((STRETCH_S, np.array(end, dtype=np.float64)))
    out, prev = [], np.array(start, dtype=np.float64)
    for duration, target in keys:
        n = int(round(duration * fps))
        s = min_jerk(np.arange(1, n + 1) / n)[:, None]
        out.append(prev + (target - prev) * s)
        prev = target
    return np.concatenate(out)


def pd_rollout(q_start: np.ndarray, targets: np.ndarray, fps: float) -> np.ndarray:
    """Simulate the G1 from ``q_start`` under PD to ``targets`` (T, 29); return (T + 1, 36).

    The first row is the state after ``SETTLE_S`` holding ``targets[0]``'s start pose
    (``q_start``'s joints); row t + 1 follows target t.
    """
    model = g1.load_model()
    model.opt.timestep = SIM_DT
    data = mujoco.MjData(model)
    data.qpos[:] = q_start
    mujoco.mj_forward(model, data)
    substeps = int(round(1.0 / (fps * SIM_DT)))
    for _ in range(int(round(SETTLE_S * fps)) * substeps):
        data.ctrl[:] = q_start[7:]
        mujoco.mj_step(model, data)
    frames = [data.qpos.copy()]
    for target in targets:
        data.ctrl[:] = target
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        frames.append(data.qpos.copy())
    return np.array(frames)


def _smooth(qpos: np.ndarray) -> np.ndarray:
    """Gaussian-smooth positions, joints and (sign-continuous) quaternions of (T, 36) frames."""
    out = gaussian_filter1d(qpos, SMOOTHING, axis=0, mode="nearest")
    quat = gaussian_filter1d(continuous_quats(qpos[:, 3:7]), SMOOTHING, axis=0, mode="nearest")
    out[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    return out


def _floor_depth(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """Return each frame's deepest penetration of the robot into the floor, m (>= 0)."""
    data = mujoco.MjData(model)
    depth = np.zeros(len(qpos))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        if data.ncon:
            depth[t] = max(0.0, -float(data.contact.dist[: data.ncon].min()))
    return depth


def _place(qpos: np.ndarray, onto: np.ndarray) -> np.ndarray:
    """Turn (about z) and shift frames on the floor so the last lies along and on ``onto``."""
    yaw = long_axis_yaw(onto[3:7]) - long_axis_yaw(qpos[-1, 3:7])
    turn = Rotation.from_rotvec([0.0, 0.0, yaw])
    out = qpos.copy()
    out[:, :3] = turn.apply(qpos[:, :3])
    out[:, 3:7] = xyzw_to_wxyz((turn * Rotation.from_quat(wxyz_to_xyzw(qpos[:, 3:7]))).as_quat())
    out[:, :2] += onto[:2] - out[-1, :2]
    return out


def _blend_onto(qpos: np.ndarray, onto: np.ndarray, frames: int) -> np.ndarray:
    """Blend the last ``frames`` frames onto ``onto`` (min-jerk); the last frame becomes it."""
    out = qpos.copy()
    w = min_jerk(np.arange(1, frames + 1) / frames)
    tail = slice(len(qpos) - frames, len(qpos))
    for i, t in enumerate(range(tail.start, tail.stop)):
        slerp = Slerp(
            [0.0, 1.0], Rotation.from_quat(wxyz_to_xyzw(np.stack([qpos[t, 3:7], onto[3:7]])))
        )
        out[t, 3:7] = xyzw_to_wxyz(slerp([w[i]]).as_quat()[0])
    out[tail, :3] = qpos[tail, :3] + (onto[:3] - qpos[tail, :3]) * w[:, None]
    out[tail, 7:] = qpos[tail, 7:] + (onto[7:] - qpos[tail, 7:]) * w[:, None]
    out[-1] = onto
    return out


def roll_over(get_up: MotionClip) -> MotionClip:
    """Build roll_over, ending on ``get_up``'s first frame (deterministic per mujoco build)."""
    fps = get_up.fps
    onto = get_up.qpos()[0].copy()
    q_start = prone_qpos(onto)
    targets = joint_program(q_start[7:], onto[7:], fps)
    qpos = _smooth(pd_rollout(q_start, targets, fps))
    model = g1.load_model(copy=False)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    qpos[:, 7:] = np.clip(qpos[:, 7:], lo, hi)
    qpos = _blend_onto(_place(qpos, onto), onto, int(round(BLEND_S * fps)))
    # Smoothing and the blend's joint paths sink a limb into the floor here and there.
    lift = maximum_filter1d(_floor_depth(model, qpos), size=9)
    qpos[:, 2] += gaussian_filter1d(lift, 2.0)
    qpos[-1] = onto
    quat = continuous_quats(qpos[:, 3:7])
    if np.dot(quat[-1], onto[3:7]) < 0:  # end on get_up's own sign, as the graph compares them
        quat = -quat
    quat[-1] = onto[3:7]
    return clip_from_qpos(
        "roll_over", fps, qpos[:, :3], quat, qpos[:, 7:], model=model, tags=("ground",)
    )
