"""Pure tracking metrics of the paper's Table I over (robot, reference) trajectories (layer: eval).

Every function takes whole trajectories of one trial, T frames at the policy rate (one frame =
one 50 Hz control step), K keypoints (the tracked bodies + head of ``FrameTable``) and J = 29
joints, and returns per-frame values; :func:`masked_mean` reduces them over the frames that
count ("imitation" frames, see ``trials``). Definitions (paper Sec. IV-A "Evaluation Metric";
velocity/acceleration errors as in PHC/ASAP ``compute_metrics_lite``: finite differences of
positions per frame, world frame):

- ``E_g-mpbpe``  = mean_k || p_k - p^_k ||                         (m)
- ``E_mpbpe``    = mean_k || L(p_k) - L^(p^_k) ||, L = root heading frame (``to_local``)  (m)
- ``E_mpjpe``    = mean_j | q_j - q^_j |                           (rad)
- ``E_mpjve``    = mean_j | dq_j - dq^_j |,  dq_t = q_{t+1} - q_t      (rad/frame)
- ``E_mpbve``    = mean_k || dp_k - dp^_k ||, dp_t = p_{t+1} - p_t     (m/frame)
- ``E_mpbae``    = mean_k || d2p_k - d2p^_k ||, d2p_t = p_{t+2} - 2 p_{t+1} + p_t  (m/frame^2)
- ``NR``         = 1/T sum_t r_t / r_max, r_max = sum of the positive task weights (every
  task kernel is exp(-x) <= 1, penalties are <= 0), so r_bar_t <= 1.
- ``swing air``  = of the frames where a reference foot is in the air (swings begun within
  the trial, :func:`begun_swings`), the share where the robot's is off the floor too. Ours,
  not the paper's: it tells whether a skill is performed, not only survived.

A trial fails at the first imitation frame whose ``E_mpbpe`` exceeds 0.5 m (paper: "average
body position error relative to the root frame exceeds 0.5 meters at any point").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from switch_app.sim.rewards import RewardCfg
from switch_app.sim.state import to_local

FAIL_THRESHOLD = 0.5
"""E_mpbpe above which a trial has failed, m (paper Sec. IV-A)."""
METRIC_NAMES = ("g_mpbpe", "mpbpe", "mpjpe", "mpjve", "mpbve", "mpbae")
"""Tracking errors in Table I column order (after SSR and NR)."""


@dataclass(frozen=True, eq=False)
class TrackingTrace:
    """One trial's recorded robot and reference, T frames (one per control step)."""

    robot_body_pos_w: np.ndarray
    """(T, K, 3) measured keypoint positions, m."""
    ref_body_pos_w: np.ndarray
    """(T, K, 3) reference keypoint positions, m."""
    robot_root_pos_w: np.ndarray
    """(T, 3)."""
    robot_root_quat_w: np.ndarray
    """(T, 4) wxyz."""
    ref_root_pos_w: np.ndarray
    """(T, 3)."""
    ref_root_quat_w: np.ndarray
    """(T, 4) wxyz."""
    robot_joint_pos: np.ndarray
    """(T, J) rad."""
    ref_joint_pos: np.ndarray
    """(T, J) rad."""
    reward: np.ndarray
    """(T,) weighted reward per frame before dt and without the termination bonus."""
    imitating: np.ndarray
    """(T,) bool: the frame counts for the metrics (the policy is tracking the reference)."""


# --- per-frame errors ---------------------------------------------------------------------
def g_mpbpe(robot_body_pos_w: np.ndarray, ref_body_pos_w: np.ndarray) -> np.ndarray:
    """Global mean per-body position error (T,), m, from keypoints (T, K, 3)."""
    return np.linalg.norm(robot_body_pos_w - ref_body_pos_w, axis=-1).mean(-1)


def mpbpe(
    robot_body_pos_w: np.ndarray,
    robot_root_pos_w: np.ndarray,
    robot_root_quat_w: np.ndarray,
    ref_body_pos_w: np.ndarray,
    ref_root_pos_w: np.ndarray,
    ref_root_quat_w: np.ndarray,
) -> np.ndarray:
    """Root-relative mean per-body position error (T,), m: each side in its own heading frame.

    Same frame as the env's termination check (``TrackingEnv.tracking_errors``): xy relative
    to the root, yaw removed, height kept, so it is invariant to global xy and yaw.
    """
    r = to_local(robot_body_pos_w, robot_root_pos_w, robot_root_quat_w)
    f = to_local(ref_body_pos_w, ref_root_pos_w, ref_root_quat_w)
    return np.linalg.norm(r - f, axis=-1).mean(-1)


def mpjpe(robot_joint_pos: np.ndarray, ref_joint_pos: np.ndarray) -> np.ndarray:
    """Mean per-joint position error (T,), rad, from joint angles (T, J)."""
    return np.abs(robot_joint_pos - ref_joint_pos).mean(-1)


def mpjve(robot_joint_pos: np.ndarray, ref_joint_pos: np.ndarray) -> np.ndarray:
    """Mean per-joint velocity error (T-1,), rad/frame: first differences of joint angles."""
    d = np.diff(robot_joint_pos, axis=0) - np.diff(ref_joint_pos, axis=0)  # (T-1, J)
    return np.abs(d).mean(-1)


def mpbve(robot_body_pos_w: np.ndarray, ref_body_pos_w: np.ndarray) -> np.ndarray:
    """Mean per-body velocity error (T-1,), m/frame: first differences of world positions."""
    d = np.diff(robot_body_pos_w, axis=0) - np.diff(ref_body_pos_w, axis=0)  # (T-1, K, 3)
    return np.linalg.norm(d, axis=-1).mean(-1)


def mpbae(robot_body_pos_w: np.ndarray, ref_body_pos_w: np.ndarray) -> np.ndarray:
    """Mean per-body acceleration error (T-2,), m/frame^2: second differences of positions."""
    d = np.diff(robot_body_pos_w, n=2, axis=0) - np.diff(ref_body_pos_w, n=2, axis=0)
    return np.linalg.norm(d, axis=-1).mean(-1)  # (T-2,)


# --- reward ---------------------------------------------------------------------------------
def max_reward(cfg: RewardCfg) -> float:
    """Largest weighted reward one frame can earn: the sum of positive task-term weights."""
    w = [t.weight for t in cfg.terms.values() if t is not None and t.kind == "task"]
    return float(sum(x for x in w if x > 0))


def normalised_reward(reward: np.ndarray, r_max: float) -> np.ndarray:
    """Per-frame normalised reward r_t / r_max (<= 1; penalties can make it negative)."""
    return np.asarray(reward, dtype=np.float64) / r_max


# --- masks and reductions ------------------------------------------------------------------
def window_mask(mask: np.ndarray, order: int) -> np.ndarray:
    """(T-order,) bool: every frame of the (order+1)-frame difference window is in ``mask``."""
    mask = np.asarray(mask, dtype=bool)
    n = len(mask) - order
    if n <= 0:
        return np.zeros(0, dtype=bool)
    out = mask[:n].copy()
    for k in range(1, order + 1):
        out &= mask[k : k + n]
    return out


def masked_sum_count(values: np.ndarray, mask: np.ndarray) -> tuple[float, int]:
    """Return (sum over masked frames, number of masked frames) for pooling across trials."""
    mask = np.asarray(mask, dtype=bool)
    return float(np.sum(np.asarray(values)[mask])), int(mask.sum())


def masked_mean(values: np.ndarray, mask: np.ndarray) -> float:
    """Mean over masked frames; NaN when none is masked."""
    s, n = masked_sum_count(values, mask)
    return s / n if n else float("nan")


def first_failure(
    mpbpe_t: np.ndarray, imitating: np.ndarray, threshold: float = FAIL_THRESHOLD
) -> int | None:
    """Index of the first imitation frame with E_mpbpe > ``threshold``; None if there is none."""
    bad = np.flatnonzero((np.asarray(mpbpe_t) > threshold) & np.asarray(imitating, dtype=bool))
    return int(bad[0]) if len(bad) else None


def rising_edges(flag: np.ndarray) -> np.ndarray:
    """Return the indices where a (T,) bool flag turns on (on at frame 0 counts)."""
    f = np.asarray(flag, dtype=bool)
    return np.flatnonzero(f & ~np.concatenate([[False], f[:-1]]))


def begun_swings(ref_air: np.ndarray) -> np.ndarray:
    """(T, F) bool: the frames of the reference's foot swings that begin within the trace.

    ``ref_air`` (T, F) marks the frames where a reference foot is off the floor; a swing is
    a run of them. One already under way at frame 0 is left out: a trial that starts there
    puts the robot's foot in the air with the reference's (reference state initialisation),
    so that swing would count as lifted whatever the policy does.
    """
    air = np.asarray(ref_air, dtype=bool)
    out = air.copy()
    for f in range(air.shape[1]):
        if len(air) and air[0, f]:
            down = np.flatnonzero(~air[:, f])
            out[: down[0] if len(down) else len(air), f] = False
    return out


def swing_air(ref_air: np.ndarray, robot_air: np.ndarray, mask: np.ndarray) -> tuple[int, int]:
    """Return (frames the robot's foot is off the floor, frames) over the reference's swings.

    Counted are the frames of :func:`begun_swings` within ``mask`` (T,), per foot. Their share
    tells a step or a kick from a shuffle or a sway on both feet, which completion, SSR and
    E_g-mpbpe do not: one foot 0.3 m off of 15 keypoints moves the mean by 0.02 m.
    """
    swings = begun_swings(ref_air) & np.asarray(mask, dtype=bool)[:, None]
    return int((swings & np.asarray(robot_air, dtype=bool)).sum()), int(swings.sum())


def resume_index(ok: np.ndarray, start: int, hold: int) -> int | None:
    """First index i >= ``start`` with ``ok[i : i + hold]`` all true (tracking resumed)."""
    ok = np.asarray(ok, dtype=bool)
    hold = max(int(hold), 1)
    if len(ok) - start < hold:
        return None
    run = np.convolve(ok[start:].astype(np.int64), np.ones(hold, np.int64), "valid")  # window sums
    hit = np.flatnonzero(run == hold)
    return start + int(hit[0]) if len(hit) else None


# --- one trial ------------------------------------------------------------------------------
def per_frame_errors(tr: TrackingTrace) -> dict[str, np.ndarray]:
    """Every Table I error of a trace: name -> per-frame values ((T,), (T-1,) or (T-2,))."""
    return {
        "g_mpbpe": g_mpbpe(tr.robot_body_pos_w, tr.ref_body_pos_w),
        "mpbpe": mpbpe(
            tr.robot_body_pos_w,
            tr.robot_root_pos_w,
            tr.robot_root_quat_w,
            tr.ref_body_pos_w,
            tr.ref_root_pos_w,
            tr.ref_root_quat_w,
        ),
        "mpjpe": mpjpe(tr.robot_joint_pos, tr.ref_joint_pos),
        "mpjve": mpjve(tr.robot_joint_pos, tr.ref_joint_pos),
        "mpbve": mpbve(tr.robot_body_pos_w, tr.ref_body_pos_w),
        "mpbae": mpbae(tr.robot_body_pos_w, tr.ref_body_pos_w),
    }


_ORDER = {"g_mpbpe": 0, "mpbpe": 0, "mpjpe": 0, "mpjve": 1, "mpbve": 1, "mpbae": 2}


def trace_sums(
    tr: TrackingTrace, r_max: float, upto: int | None = None
) -> dict[str, tuple[float, int]]:
    """Pooled (sum, count) of NR and every error over imitation frames up to frame ``upto``.

    ``upto`` (inclusive, e.g. the failure frame) cuts the trace: after a failure the robot is
    no longer imitating, and the paper's errors of a failed policy (Base: SSR 2 %, E_mpbpe
    0.12 m) are clearly not dominated by post-failure frames.
    """
    mask = np.asarray(tr.imitating, dtype=bool).copy()
    if upto is not None:
        mask[upto + 1 :] = False
    out = {"nr": masked_sum_count(normalised_reward(tr.reward, r_max), mask)}
    for name, v in per_frame_errors(tr).items():
        out[name] = masked_sum_count(v, window_mask(mask, _ORDER[name]))
    return out


def pooled_means(sums: list[dict[str, tuple[float, int]]]) -> dict[str, float]:
    """Frame-weighted means across trials: sum of sums / sum of counts, per metric."""
    keys = sums[0].keys() if sums else ("nr", *METRIC_NAMES)
    out = {}
    for k in keys:
        s = sum(d[k][0] for d in sums)
        n = sum(d[k][1] for d in sums)
        out[k] = s / n if n else float("nan")
    return out
