"""Left-right mirror of observations and actions (layer: sim).

Symmetry augmentation (Mittal et al., ICRA 2024; rsl_rl's ``Symmetry`` extension) needs, for
every observation vector, the observation the mirrored robot would see. Each term of the
layout (``observations.layout``) mirrors in its own way; all are a permutation and a sign, so
one ``(perm, sign)`` pair per observation group does it: ``mirrored = obs[..., perm] * sign``.

- keypoints in a root/heading frame: swap left/right bodies, negate y;
- joint quantities (positions, velocities, actions): swap left/right joints, negate roll/yaw;
- gravity and linear velocities in a body frame: negate y;
- angular velocity (a pseudo-vector): negate x and z;
- the 6D orientation error (first two columns of R): R' = M R M with M = diag(1, -1, 1), so
  the first column's signs are (1, -1, 1) and the second's (-1, 1, -1);
- a lookahead's root (x, y, z, cos, sin of the heading change): negate y and sin;
- kappa and heights are unchanged.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from switch_app.robot.symmetry import PSEUDO_SIGN, VEC_SIGN, Mirror
from switch_app.sim.observations import privileged_layout

_MAT6_SIGN = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
_AHEAD_ROOT_SIGN = np.array([1.0, -1.0, 1.0, 1.0, -1.0])
_AHEAD = re.compile(r"^ahead\d+_(joint_pos|root)$")


@dataclass(frozen=True)
class ObsMirror:
    """Permutation and sign that mirror one observation group."""

    perm: np.ndarray
    sign: np.ndarray

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return obs[..., self.perm] * self.sign


def _term(name: str, size: int, m: Mirror) -> tuple[np.ndarray, np.ndarray]:
    """(perm, sign) of one layout term, indices relative to the term's start."""
    k = len(m.body_perm)
    j = len(m.joint_perm)
    if name in ("ref_keypoints_local", "robot_keypoints_local", "keypoint_error_local"):
        if size != 3 * k:
            raise ValueError(f"observation term {name}: size {size}, expected 3 x {k} keypoints")
        perm = (3 * m.body_perm[:, None] + np.arange(3)).reshape(-1)
        return perm, np.tile(VEC_SIGN, k)
    ahead = _AHEAD.match(name)
    if ahead and ahead[1] == "root":
        if size != 5:
            raise ValueError(f"observation term {name}: size {size}, expected 5")
        return np.arange(5), _AHEAD_ROOT_SIGN.copy()
    if name in ("ref_joint_pos", "prev_action", "joint_pos_rel", "joint_vel") or ahead:
        if size != j:
            raise ValueError(f"observation term {name}: size {size}, expected {j} joints")
        return m.joint_perm.copy(), m.joint_sign.copy()
    if name in ("gravity_b", "root_lin_vel_b"):
        return np.arange(3), VEC_SIGN.copy()
    if name == "root_ang_vel_b":
        return np.arange(3), PSEUDO_SIGN.copy()
    if name == "root_ori_error_mat6":
        return np.arange(6), _MAT6_SIGN.copy()
    if name in ("kappa", "heights"):
        return np.arange(size), np.ones(size)
    raise ValueError(f"observation term {name!r}: no mirror rule")


def group_mirror(terms: list[tuple[str, int]], m: Mirror) -> ObsMirror:
    """Return the mirror of a concatenation of ``(name, size)`` terms."""
    perms, signs, start = [], [], 0
    for name, size in terms:
        p, s = _term(name, int(size), m)
        perms.append(p + start)
        signs.append(s)
        start += int(size)
    return ObsMirror(np.concatenate(perms), np.concatenate(signs))


def actor_terms(layout: dict) -> list[tuple[str, int]]:
    """Flatten an actor layout (guidance, then ``history`` proprio steps) into terms."""
    terms = [tuple(t) for t in layout["guidance"]]
    for _ in range(int(layout["history"])):
        terms += [tuple(t) for t in layout["proprio"]]
    return terms


def critic_terms(layout: dict, num_keypoints: int) -> list[tuple[str, int]]:
    """Actor terms plus the privileged ones (``observations.privileged``)."""
    return actor_terms(layout) + privileged_layout(num_keypoints)


def env_mirrors(env) -> tuple[ObsMirror, ObsMirror]:
    """Return the (actor, critic) observation mirrors of a ``TrackingEnv``."""
    layout = env.obs_layout()
    k = len(env.mirror.body_perm)
    return (
        group_mirror(actor_terms(layout), env.mirror),
        group_mirror(critic_terms(layout, k), env.mirror),
    )
