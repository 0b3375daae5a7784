"""Fallen states: where real falls leave the robot, relative to its reference (layer: sim).

A robot knocked over and damped lies wherever its limbs landed: on its back, side or front,
limbs scattered, never in the pose of get_up's first frames. ``switch fallen`` collects such
states from the real runtime (500 N pushes, e-stop, damping, the scheduler's recovery entry)
and stores each one in the planar frame of the reference root the scheduler laid on it. A
training reset into a lying frame can then start from one of them, placed on that frame's
root the same way (``LyingStartCfg.fallen_states``), so the policy learns get_up from the
states the scheduler will hand it.

File: an uncompressed npz (no pickle) with ``qpos`` (N, 36), ``qvel`` (N, 35), ``meta`` (JSON:
format version, N, how it was made, sha256 of the arrays). Written atomically; a file that
is truncated, foreign, of another format or failing its checksum is refused with its path.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from switch_app.atomic import array_checksum, atomic_write
from switch_app.reference.frame import quat_mul, yaw_of, yaw_quat

FORMAT_VERSION = 2
"""Bump when the arrays, their frame or the checksum change (2: ``atomic.array_checksum``)."""
NQ, NV = 36, 35
"""G1 free-joint qpos / qvel sizes (7 + 29, 6 + 29)."""


class FallenStatesError(ValueError):
    """A fallen-states file is unusable; the message names the file and what is wrong."""


@dataclass(frozen=True)
class FallenStates:
    """N robot states, each in the planar frame of the reference root it was paired with.

    In that frame the reference root is at x = y = 0 with heading 0; heights, tilts, joints
    and body-frame angular velocities are as measured.
    """

    qpos: np.ndarray
    """(N, 36) root position, wxyz quaternion, 29 joints."""
    qvel: np.ndarray
    """(N, 35) root linear velocity (world axes), angular velocity (body axes), 29 joints."""
    meta: dict = field(default_factory=dict)
    """How the states were made (policy, pushes, seed, ...)."""

    def __len__(self) -> int:
        return len(self.qpos)


def to_reference_frame(
    qpos: np.ndarray, qvel: np.ndarray, ref_xy: np.ndarray, ref_yaw: float
) -> tuple[np.ndarray, np.ndarray]:
    """Express one world state (36,), (35,) in the planar frame of a reference root."""
    return _planar(qpos, qvel, -float(ref_yaw), np.zeros(2), -np.asarray(ref_xy, np.float64))


def place_on(
    qpos: np.ndarray, qvel: np.ndarray, ref_xy: np.ndarray, ref_yaw: float
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`to_reference_frame`: put a stored state on a world reference root."""
    return _planar(qpos, qvel, float(ref_yaw), np.asarray(ref_xy, np.float64), np.zeros(2))


def _planar(qpos, qvel, yaw: float, after: np.ndarray, before: np.ndarray):
    """Return the state translated by ``before``, turned by ``yaw`` about z, then by ``after``."""
    q, v = np.array(qpos, np.float64), np.array(qvel, np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    q[:2] = rot @ (q[:2] + before) + after
    q[3:7] = quat_mul(yaw_quat(np.array(yaw)), q[3:7])
    q[3:7] /= np.linalg.norm(q[3:7])
    v[:2] = rot @ v[:2]  # free-joint linear velocity is in world axes; angular in body axes
    return q, v


def reference_pose(root_pos_w: np.ndarray, root_quat_w: np.ndarray) -> tuple[np.ndarray, float]:
    """Return (xy (2,), heading) of a reference root: what the states are placed by."""
    return np.asarray(root_pos_w[:2], np.float64), float(yaw_of(np.asarray(root_quat_w, float)))


def _checksum(qpos: np.ndarray, qvel: np.ndarray) -> str:
    return array_checksum({"qpos": qpos.astype(np.float64), "qvel": qvel.astype(np.float64)})


def save_fallen_states(states: FallenStates, path: Path) -> None:
    """Write ``states`` to ``path`` atomically (temp file in the same folder + os.replace)."""
    path = Path(path)
    _check(states.qpos, states.qvel, path)
    qpos, qvel = states.qpos.astype(np.float64), states.qvel.astype(np.float64)
    meta = {
        **states.meta,
        "format_version": FORMAT_VERSION,
        "count": len(qpos),
        "checksum": _checksum(qpos, qvel),
    }
    with atomic_write(path) as fh:
        np.savez(fh, meta=np.array(json.dumps(meta)), qpos=qpos, qvel=qvel)


def load_fallen_states(path: Path) -> FallenStates:
    """Read and verify a fallen-states file; raise FallenStatesError when it is unusable."""
    path = Path(path)
    if not path.is_file():
        raise FallenStatesError(
            f"{path}: no such fallen-states file (make one with `switch fallen --out {path}`)"
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = {"meta", "qpos", "qvel"} - set(z.files)
            if missing:
                raise FallenStatesError(
                    f"{path}: missing {sorted(missing)}: not a Switch fallen-states file"
                )
            meta, qpos, qvel = json.loads(str(z["meta"])), z["qpos"], z["qvel"]
    except FallenStatesError:
        raise
    except Exception as e:  # BadZipFile, EOFError, ValueError on truncation, JSON errors
        raise FallenStatesError(f"{path}: unreadable ({type(e).__name__}: {e})") from e
    if meta.get("format_version") != FORMAT_VERSION:
        raise FallenStatesError(
            f"{path}: meta.format_version is {meta.get('format_version')!r}, "
            f"expected {FORMAT_VERSION}"
        )
    _check(qpos, qvel, path)
    if meta.get("checksum") != _checksum(qpos, qvel):
        raise FallenStatesError(f"{path}: checksum mismatch (corrupt file)")
    return FallenStates(qpos.astype(np.float64), qvel.astype(np.float64), meta)


def _check(qpos: np.ndarray, qvel: np.ndarray, path: Path) -> None:
    """Raise FallenStatesError unless qpos (N, 36) and qvel (N, 35) are usable states."""
    if qpos.ndim != 2 or qpos.shape[1] != NQ or len(qpos) == 0:
        raise FallenStatesError(
            f"{path}: field 'qpos' has shape {qpos.shape}, expected (N>0, {NQ})"
        )
    if qvel.shape != (len(qpos), NV):
        raise FallenStatesError(
            f"{path}: field 'qvel' has shape {qvel.shape}, expected ({len(qpos)}, {NV})"
        )
    if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
        raise FallenStatesError(f"{path}: fields 'qpos'/'qvel' hold NaN or inf")
    norm = np.linalg.norm(qpos[:, 3:7], axis=1)
    if np.any(np.abs(norm - 1.0) > 1e-3):
        raise FallenStatesError(f"{path}: field 'qpos' has root quaternions that are not unit")
