"""MotionClip: the one canonical motion form, and its npz file (layer: motion).

Conventions, stated once for the whole project:
- quaternions are **wxyz** everywhere (MuJoCo's order);
- joint arrays are in Unitree SDK order, which is the G1 MJCF hinge order (``qpos[7:]``);
- ``_w`` arrays are in the world frame; velocities are per second.

The npz schema is close to BeyondMimic's (``fps``, ``joint_pos``, ``joint_vel``,
``body_pos_w``, ``body_quat_w``, ``body_lin_vel_w``, ``body_ang_vel_w``) plus the root
state, per-foot contact labels, body names and a schema version.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from switch_app.atomic import atomic_write

SCHEMA_VERSION = 1
NUM_JOINTS = 29

_ARRAY_FIELDS = (
    "root_pos_w",
    "root_quat_w",
    "joint_pos",
    "joint_vel",
    "body_pos_w",
    "body_quat_w",
    "body_lin_vel_w",
    "body_ang_vel_w",
    "contact",
)


class MotionError(ValueError):
    """Bad motion input: the message names the file, the field and what was expected."""


@dataclass(frozen=True, eq=False)
class MotionClip:
    """One skill's reference motion at a fixed frame rate.

    T frames, B bodies (all robot bodies of the model, in model order).
    """

    name: str
    """Skill name."""
    fps: float
    """Frames per second (50 for the policy rate)."""
    root_pos_w: np.ndarray
    """(T, 3) root (pelvis) position, m."""
    root_quat_w: np.ndarray
    """(T, 4) root orientation, wxyz, unit norm."""
    joint_pos: np.ndarray
    """(T, 29) joint angles, rad."""
    joint_vel: np.ndarray
    """(T, 29) joint velocities, rad/s."""
    body_pos_w: np.ndarray
    """(T, B, 3) body positions from our FK, m."""
    body_quat_w: np.ndarray
    """(T, B, 4) body orientations, wxyz."""
    body_lin_vel_w: np.ndarray
    """(T, B, 3) body linear velocities, m/s."""
    body_ang_vel_w: np.ndarray
    """(T, B, 3) body angular velocities (world frame), rad/s."""
    contact: np.ndarray
    """(T, 2) bool reference foot contact labels (left, right)."""
    body_names: tuple[str, ...]
    """(B,) body names matching axis 1 of the body arrays."""
    tags: tuple[str, ...] = ()
    """Free-form labels, e.g. ``recovery`` or ``ground``."""

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.joint_pos.shape[0])

    @property
    def duration(self) -> float:
        """Clip length in seconds ((T - 1) / fps)."""
        return (self.num_frames - 1) / self.fps

    def qpos(self) -> np.ndarray:
        """Return (T, 36) MuJoCo qpos: root pos, root quat (wxyz), joints."""
        return np.concatenate([self.root_pos_w, self.root_quat_w, self.joint_pos], axis=1)

    def body_index(self, name: str) -> int:
        """Return the index of a body on axis 1 of the body arrays."""
        try:
            return self.body_names.index(name)
        except ValueError:
            raise KeyError(f"clip '{self.name}' has no body '{name}'") from None

    def content_hash(self) -> str:
        """Return a sha256 over the clip's data (not its file name or mtime)."""
        h = hashlib.sha256()
        h.update(f"{self.name}|{self.fps!r}|{','.join(self.body_names)}|{self.tags}".encode())
        for f in _ARRAY_FIELDS:
            a = np.ascontiguousarray(getattr(self, f))
            h.update(f"{f}{a.dtype}{a.shape}".encode())
            h.update(a.tobytes())
        return h.hexdigest()

    def lock(self) -> MotionClip:
        """Make every array of the clip read-only (for a clip many readers share); return it."""
        for f in _ARRAY_FIELDS:
            getattr(self, f).flags.writeable = False
        return self

    def slice(self, start: int, stop: int, name: str | None = None) -> MotionClip:
        """Return frames [start, stop) as a new clip."""
        kw = {f: getattr(self, f)[start:stop] for f in _ARRAY_FIELDS}
        return MotionClip(
            name=name or self.name, fps=self.fps, body_names=self.body_names, tags=self.tags, **kw
        )

    def validate(self, source: str = "<clip>") -> None:
        """Check shapes, finiteness and unit quaternions; raise MotionError naming the field."""
        t = self.num_frames
        if t < 2:
            raise MotionError(f"{source}: joint_pos: expected at least 2 frames, got {t}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise MotionError(f"{source}: fps: expected a positive number, got {self.fps}")
        b = len(self.body_names)
        shapes = {
            "root_pos_w": (t, 3),
            "root_quat_w": (t, 4),
            "joint_pos": (t, NUM_JOINTS),
            "joint_vel": (t, NUM_JOINTS),
            "body_pos_w": (t, b, 3),
            "body_quat_w": (t, b, 4),
            "body_lin_vel_w": (t, b, 3),
            "body_ang_vel_w": (t, b, 3),
            "contact": (t, 2),
        }
        for f, shape in shapes.items():
            a = getattr(self, f)
            if a.shape != shape:
                raise MotionError(f"{source}: {f}: expected shape {shape}, got {a.shape}")
            if f != "contact" and not np.all(np.isfinite(a)):
                row = int(np.argwhere(~np.isfinite(a))[0, 0])
                raise MotionError(f"{source}: {f}: non-finite value at frame {row}")
        for f in ("root_quat_w", "body_quat_w"):
            norm = np.linalg.norm(getattr(self, f), axis=-1)
            bad = np.abs(norm - 1.0) > 1e-3
            if np.any(bad):
                row = int(np.argwhere(bad)[0, 0])
                raise MotionError(f"{source}: {f}: non-unit quaternion at frame {row}")


def save_clip(clip: MotionClip, path: Path) -> None:
    """Write a clip to ``path`` (.npz) atomically: temp file in the same folder + rename."""
    clip.validate(str(path))
    arrays = {f: getattr(clip, f) for f in _ARRAY_FIELDS}
    with atomic_write(path) as fh:
        np.savez_compressed(
            fh,
            schema_version=np.array(SCHEMA_VERSION),
            name=np.array(clip.name),
            fps=np.array([clip.fps]),
            body_names=np.array(clip.body_names),
            tags=np.array(clip.tags, dtype=str),
            **arrays,
        )


def load_clip(path: Path) -> MotionClip:
    """Read a clip written by :func:`save_clip`; a truncated or foreign file raises MotionError."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if "schema_version" not in z.files:
                raise MotionError(
                    f"{path}: schema_version: missing; not a Switch clip "
                    f"(import BeyondMimic npz files with `switch motions import`)"
                )
            version = int(z["schema_version"])
            if version != SCHEMA_VERSION:
                raise MotionError(
                    f"{path}: schema_version: expected {SCHEMA_VERSION}, got {version}"
                )
            kw = {f: z[f] for f in _ARRAY_FIELDS}
            clip = MotionClip(
                name=str(z["name"]),
                fps=float(z["fps"][0]),
                body_names=tuple(str(s) for s in z["body_names"]),
                tags=tuple(str(s) for s in z["tags"]),
                **kw,
            )
    except MotionError:
        raise
    except KeyError as e:
        raise MotionError(f"{path}: {e.args[0]}: missing field") from e
    except Exception as e:  # zipfile.BadZipFile, EOFError, ValueError on truncation
        raise MotionError(f"{path}: not a readable npz clip ({type(e).__name__}: {e})") from e
    clip.validate(str(path))
    return clip


def clip_field_names() -> tuple[str, ...]:
    """Return the dataclass field names (for docs and tests)."""
    return tuple(f.name for f in fields(MotionClip))
