"""Left-right mirror of the G1 (layer: robot).

The G1 is mirror-symmetric about its sagittal (x-z) plane. Mirroring swaps every ``left_`` and
``right_`` joint and body; a hinge whose axis lies in that plane's normal direction (pitch,
about y) keeps its sign, and one about x or z (roll, yaw) flips it, because a reflection
y -> -y maps an angular quantity (a pseudo-vector) (wx, wy, wz) to (-wx, wy, -wz). The maps
are derived from names and axes and checked against MuJoCo's kinematics in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

VEC_SIGN = np.array([1.0, -1.0, 1.0])
"""Mirror of a polar vector (position, linear velocity, gravity) in a body or heading frame."""
PSEUDO_SIGN = np.array([-1.0, 1.0, -1.0])
"""Mirror of a pseudo-vector (angular velocity, rotation axis) in a body or heading frame."""


def _swap(name: str) -> str:
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


def name_permutation(names: tuple[str, ...] | list[str]) -> np.ndarray:
    """Return ``perm`` with ``mirrored[i] = x[perm[i]]``: each name's left/right counterpart."""
    index = {n: i for i, n in enumerate(names)}
    missing = [n for n in names if _swap(n) not in index]
    if missing:
        raise ValueError(f"no mirror counterpart for {missing}")
    return np.array([index[_swap(n)] for n in names], np.int64)


def joint_signs(joint_names: tuple[str, ...] | list[str]) -> np.ndarray:
    """Return (J,) +1 for pitch joints and -1 for roll and yaw joints (G1 axis convention)."""
    signs = []
    for n in joint_names:
        if "pitch" in n or "knee" in n or "elbow" in n:
            signs.append(1.0)
        elif "roll" in n or "yaw" in n:
            signs.append(-1.0)
        else:
            raise ValueError(f"joint {n!r}: cannot tell its axis from the name")
    return np.array(signs)


@dataclass(frozen=True)
class Mirror:
    """Index maps that mirror joint-space and keypoint-space quantities."""

    joint_perm: np.ndarray
    """(J,) joint permutation."""
    joint_sign: np.ndarray
    """(J,) sign applied after the permutation."""
    body_perm: np.ndarray
    """(K,) permutation of tracked keypoints (bodies, then the head site)."""

    def joints(self, q: np.ndarray) -> np.ndarray:
        """Mirror (..., J) joint positions, velocities or actions."""
        return q[..., self.joint_perm] * self.joint_sign

    def keypoints(self, p: np.ndarray) -> np.ndarray:
        """Mirror (..., K, 3) keypoint positions expressed in a root or heading frame."""
        return p[..., self.body_perm, :] * VEC_SIGN


def mirror_for(joint_names: tuple[str, ...], keypoint_names: tuple[str, ...]) -> Mirror:
    """Return the mirror maps for a robot config's joint and keypoint names."""
    return Mirror(
        joint_perm=name_permutation(joint_names),
        joint_sign=joint_signs(joint_names),
        body_perm=name_permutation(keypoint_names),
    )
