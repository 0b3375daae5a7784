"""Balance prior: analytic corrections added to the PD targets under the residual (layer: sim).

Why: with BeyondMimic's soft gains, PD on the reference alone falls within ~1.4 s (the ankles
and waist are weaker than gravity's pull, see ``switch_app.robot.stand``), so a tracker
trained from scratch spends most of its samples learning not to fall. The prior supplies the
two classic balance reflexes, relative to the reference so they vanish when the robot tracks
it exactly:
- ankle strategy: ankle pitch/roll targets move with the error of the centre of mass
  relative to the feet (robot minus reference, heading frame) and of its velocity;
- torso strategy: waist pitch/roll targets counter the torso's tilt error.
It is gated off when the reference is not upright on its feet (lying, getting up). The prior
is part of the controller: the runtime applies the same function, and the checkpoint
records its gains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from switch_app.reference.frame import ReferenceFrame
from switch_app.sim.state import RobotState, vec_to_local


@dataclass(frozen=True)
class BalancePriorCfg:
    """Gains of the balance prior (rad of target per unit error)."""

    enabled: bool = True
    """Add the corrections (measured: longer episodes and lower error early in training)."""
    com_gain: float = 20.0
    """Ankle target per metre of COM-over-feet error, rad/m."""
    com_vel_gain: float = 2.0
    """Ankle target per m/s of COM velocity error, rad s/m."""
    torso_gain: float = 2.0
    """Waist target per rad of torso tilt error."""
    max_correction: float = 0.25
    """Clip on each corrected target, rad: far off balance the prior only saturates joints."""
    min_root_height: float = 0.5
    """The prior is active only while the reference root is above this height, m."""
    support: str = "feet"
    """What the COM is balanced over. ``feet``: the mean of both feet, corrections on both
    ankles (v77 and every policy before session 36's v95). ``stance``: the feet the
    reference stands on (its contact flags; both when it has none), corrections on their
    ankles only. On one leg ``feet`` counts the swing foot: a kicking foot 0.2 m behind or
    beside the reference's reads as a 0.1 m COM error, 2 rad of ankle target at
    ``com_gain`` (clipped to ``max_correction``), put on the stance ankle and on the lifted
    one, which carries nothing."""
    one_leg_scale: float = 1.0
    """Scale on ``com_gain`` and ``com_vel_gain`` where the reference stands on one foot
    (``support`` stance only). The gains were set for two feet: in v91's kick rollouts (session
    36) the stance ankle's roll correction sat at the clip on 80 % of one-leg steps, since
    ``com_gain`` 20 reaches ``max_correction`` at 1.25 cm of COM error. Measured at 0.4
    (session 37's v99, fine-tuned from v95): the kicking foot sank (swing air 78 -> 40 %)."""


@dataclass(frozen=True)
class PriorIndex:
    """Joint and keypoint indices the prior uses."""

    ankle_pitch: np.ndarray
    ankle_roll: np.ndarray
    waist_pitch: int
    waist_roll: int
    feet: np.ndarray
    torso: int


def balance_correction(
    robot: RobotState, ref: ReferenceFrame, idx: PriorIndex, cfg: BalancePriorCfg
) -> np.ndarray:
    """Return (N, 29) additive PD-target corrections."""
    n = len(robot.qpos)
    w = _support_weights(ref, cfg.support)  # (N, 2) per foot, rows sum to 1
    rel_r = robot.com_pos_w - np.einsum("nf,nfk->nk", w, robot.body_pos_w[:, idx.feet])
    rel_f = ref.com_pos_w - np.einsum("nf,nfk->nk", w, ref.body_pos_w[:, idx.feet])
    e = (
        vec_to_local(rel_r[:, None], robot.root_quat_w)
        - vec_to_local(rel_f[:, None], ref.root_quat_w)
    )[:, 0]
    ev = (
        vec_to_local(robot.com_lin_vel_w[:, None], robot.root_quat_w)
        - vec_to_local(ref.com_lin_vel_w[:, None], ref.root_quat_w)
    )[:, 0]
    # Torso tilt in each one's heading frame (x: forward lean, y: left lean).
    tr = vec_to_local(_tilt_vec(robot.body_quat_w[:, idx.torso])[:, None], robot.root_quat_w)[:, 0]
    tf = vec_to_local(_tilt_vec(ref.body_quat_w[:, idx.torso])[:, None], ref.root_quat_w)[:, 0]
    gate = (ref.root_pos_w[:, 2] > cfg.min_root_height).astype(np.float64)[:, None]
    out = np.zeros((n, 29))
    scale = np.where(w.max(1) == 1.0, cfg.one_leg_scale, 1.0)  # one foot carries it all
    ax = scale * (cfg.com_gain * e[:, 0] + cfg.com_vel_gain * ev[:, 0])
    ay = scale * (cfg.com_gain * e[:, 1] + cfg.com_vel_gain * ev[:, 1])
    on = (w > 0).astype(np.float64)  # the ankles of the feet that carry the body
    out[:, idx.ankle_pitch] += ax[:, None] * on
    out[:, idx.ankle_roll] -= ay[:, None] * on
    tilt = np.arcsin(np.clip(tr[:, :2], -1, 1)) - np.arcsin(np.clip(tf[:, :2], -1, 1))
    out[:, idx.waist_pitch] -= cfg.torso_gain * tilt[:, 0]
    out[:, idx.waist_roll] += cfg.torso_gain * tilt[:, 1]
    return np.clip(out, -cfg.max_correction, cfg.max_correction) * gate


def _support_weights(ref: ReferenceFrame, support: str) -> np.ndarray:
    """Return (N, 2) weights of the left and right foot in the support point (rows sum to 1)."""
    n = len(ref.com_pos_w)
    if support == "feet":
        return np.full((n, 2), 0.5)
    if support != "stance":
        raise ValueError(f"balance_prior.support: expected 'feet' or 'stance', got {support!r}")
    w = np.asarray(ref.contact, dtype=np.float64).reshape(n, 2).copy()
    w[w.sum(1) == 0] = 1.0  # both feet in the air (a hop, a buffer): balance over both
    return w / w.sum(1, keepdims=True)


def _tilt_vec(q: np.ndarray) -> np.ndarray:
    """Return the world z axis (N, 3) of the body frames of wxyz quaternions (N, 4)."""
    w, x, y, z = q.T
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)


def prior_index(
    joint_names: tuple[str, ...], keypoints: tuple[str, ...], feet: tuple[str, ...]
) -> PriorIndex:
    """Return the indices the prior needs from the robot config's names."""
    j = list(joint_names)
    return PriorIndex(
        ankle_pitch=np.array([j.index(f"{s}_ankle_pitch_joint") for s in ("left", "right")]),
        ankle_roll=np.array([j.index(f"{s}_ankle_roll_joint") for s in ("left", "right")]),
        waist_pitch=j.index("waist_pitch_joint"),
        waist_roll=j.index("waist_roll_joint"),
        feet=np.array([keypoints.index(f) for f in feet]),
        torso=keypoints.index("torso_link"),
    )
