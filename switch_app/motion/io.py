"""Import LAFAN1-style CSV and BeyondMimic/mjlab NPZ motions as MotionClips (layer: motion).

Importers are pure: they read a file, check it and return a clip at ``POLICY_FPS`` built with
our own FK (``kinematics.clip_from_qpos``). Bad input raises :class:`MotionError` naming the
file, the row or field and what was expected; nothing is ever written here.

CSV (LAFAN1 / Unitree retargeting): no header, 36 columns per frame: root position xyz (m),
root quaternion **xyzw**, 29 joint angles (rad) in SDK (= MJCF) order. The frame rate is not
stored in the file, so it is a required argument.

NPZ (BeyondMimic / mjlab ``csv_to_npz``): ``fps`` [1], ``joint_pos`` [T, 29] in Isaac Lab's
interleaved joint order (or the order of an optional ``joint_names`` array), ``body_pos_w``
[T, B, 3] and ``body_quat_w`` [T, B, 4] wxyz with body 0 = pelvis (gives the root pose). The
file's velocities and other bodies are not used: we recompute them with our model.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from switch_app.motion.clip import MotionClip, MotionError, load_clip
from switch_app.motion.kinematics import POLICY_FPS, clip_from_qpos, resample, xyzw_to_wxyz
from switch_app.robot import g1

CSV_NUM_COLUMNS = 36
CSV_ROOT_COLUMNS = (
    "root_pos_x",
    "root_pos_y",
    "root_pos_z",
    "root_quat_x",
    "root_quat_y",
    "root_quat_z",
    "root_quat_w",
)
# Isaac Lab's breadth-first joint order for the G1 29-DoF, used by BeyondMimic/mjlab npz files.
ISAACLAB_JOINT_ORDER = (
    "left_hip_pitch_joint",
    "right_hip_pitch_joint",
    "waist_yaw_joint",
    "left_hip_roll_joint",
    "right_hip_roll_joint",
    "waist_roll_joint",
    "left_hip_yaw_joint",
    "right_hip_yaw_joint",
    "waist_pitch_joint",
    "left_knee_joint",
    "right_knee_joint",
    "left_shoulder_pitch_joint",
    "right_shoulder_pitch_joint",
    "left_ankle_pitch_joint",
    "right_ankle_pitch_joint",
    "left_shoulder_roll_joint",
    "right_shoulder_roll_joint",
    "left_ankle_roll_joint",
    "right_ankle_roll_joint",
    "left_shoulder_yaw_joint",
    "right_shoulder_yaw_joint",
    "left_elbow_joint",
    "right_elbow_joint",
    "left_wrist_roll_joint",
    "right_wrist_roll_joint",
    "left_wrist_pitch_joint",
    "right_wrist_pitch_joint",
    "left_wrist_yaw_joint",
    "right_wrist_yaw_joint",
)
QUAT_NORM_TOL = 0.05
"""Largest |norm - 1| of an input quaternion that is silently normalised."""
JOINT_LIMIT_TOL = 1e-3
"""Joint values this far (rad) beyond a limit still count as inside: retargeting pipelines
round the limits (the CMU G1 clips stop at 0.524 where the MJCF says 0.5236)."""
_NPZ_REQUIRED = ("fps", "joint_pos", "body_pos_w", "body_quat_w")


class JointLimitWarning(UserWarning):
    """Imported joint positions lie outside the model's joint range."""


@dataclass(frozen=True)
class JointLimitReport:
    """Joint positions outside ``model.jnt_range``, counted over the imported source frames."""

    num_values: int = 0
    """Number of (frame, joint) values outside the range."""
    num_frames: int = 0
    """Number of frames with at least one value outside."""
    worst_joint: str | None = None
    """Joint with the largest excursion."""
    worst_excess: float = 0.0
    """Largest excursion beyond a limit, rad."""
    worst_frame: int | None = None
    """Source frame of the largest excursion."""
    clamped: bool = False
    """Whether the values were clamped into the range."""

    @property
    def ok(self) -> bool:
        """True when every joint value is inside its range."""
        return self.num_values == 0

    def describe(self, source: str) -> str:
        """Return a one-line human summary naming the source."""
        if self.ok:
            return f"{source}: all joint positions inside the joint limits"
        action = "clamped" if self.clamped else "not clamped; pass clamp=True (--clamp) to clamp"
        return (
            f"{source}: {self.num_values} joint values in {self.num_frames} frames outside the "
            f"joint limits; worst {self.worst_joint} by {self.worst_excess:.4f} rad at frame "
            f"{self.worst_frame} ({action})"
        )


@dataclass(frozen=True, eq=False)
class ImportResult:
    """An imported clip plus what the importer found on the way."""

    clip: MotionClip
    """The clip at ``POLICY_FPS`` (unless it was already a Switch clip)."""
    source: Path
    """File it came from."""
    source_fps: float
    """Frame rate of the file, Hz."""
    frames: tuple[int, int]
    """Imported source frame range [start, stop)."""
    limits: JointLimitReport
    """Joint limit check over the imported frames."""


def csv_column_names() -> tuple[str, ...]:
    """Return the 36 CSV column names: root position, root quaternion xyzw, SDK joints."""
    return CSV_ROOT_COLUMNS + g1.robot_cfg().joint_names


def check_fps(source: str, fps: float | None, what: str = "fps") -> float:
    """Return ``fps`` as a float, or raise MotionError unless it is a finite positive number."""
    try:
        value = float(fps)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        value = float("nan")
    if not (np.isfinite(value) and value > 0):
        raise MotionError(f"{source}: {what}: expected a positive frame rate in Hz, got {fps!r}")
    return value


def frame_range(
    source: str, num_frames: int, start: int | None, stop: int | None
) -> tuple[int, int]:
    """Resolve a [start, stop) frame range, raising MotionError when it is out of bounds."""
    if num_frames < 2:
        raise MotionError(f"{source}: has {num_frames} frame(s); expected at least 2")
    s = 0 if start is None else int(start)
    e = num_frames if stop is None else int(stop)
    if not (0 <= s < e <= num_frames) or e - s < 2:
        raise MotionError(
            f"{source}: frame range [start, stop) = [{s}, {e}) is out of bounds: the file has "
            f"{num_frames} frames; expected 0 <= start < stop <= {num_frames}, at least 2 frames"
        )
    return s, e


def _column_count_message(path: Path, got: int, row: int, first: bool) -> str:
    """Explain a wrong column count, guessing a smaller robot when the whole file is short."""
    msg = (
        f"{path}: expected {CSV_NUM_COLUMNS} columns (3 root pos + 4 quat xyzw + 29 joints), "
        f"got {got} in row {row}"
    )
    if first and 0 < got - 7 < g1.NUM_JOINTS:
        msg += f"; is this a {got - 7}-DoF clip? Switch needs the 29-DoF G1"
    return msg


def _raise_bad_cell(path: Path, rows: list[list[str]], lines: list[int]) -> None:
    """Raise MotionError for the first cell that is not a number."""
    names = csv_column_names()
    for r, cells in enumerate(rows):
        for c, cell in enumerate(cells):
            try:
                float(cell)
            except ValueError:
                hint = "; the file must not have a header row" if r == 0 else ""
                raise MotionError(
                    f"{path}: row {lines[r]}, column {c + 1} ({names[c]}): {cell.strip()!r} "
                    f"is not a number{hint}"
                ) from None


def read_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Parse a LAFAN1-style CSV; return (T, 36) values and the (T,) 1-based row of each frame."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise MotionError(f"{path}: cannot read CSV file ({e})") from e
    rows, lines = [], []
    for i, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != CSV_NUM_COLUMNS:
            raise MotionError(_column_count_message(path, len(cells), i, first=not rows))
        rows.append(cells)
        lines.append(i)
    if not rows:
        raise MotionError(
            f"{path}: empty file; expected rows of {CSV_NUM_COLUMNS} comma-separated numbers"
        )
    try:
        data = np.array(rows, dtype=np.float64)
    except ValueError:
        _raise_bad_cell(path, rows, lines)
        raise
    bad = ~np.isfinite(data)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise MotionError(
            f"{path}: row {lines[r]}, column {c + 1} ({csv_column_names()[c]}): value "
            f"{data[r, c]}; expected a finite number"
        )
    return data, np.array(lines)


def unit_quats(q: np.ndarray, where: list[str] | np.ndarray, field: str) -> np.ndarray:
    """Normalise (T, 4) quaternions; raise MotionError naming ``where[t]`` for a bad one."""
    norm = np.linalg.norm(q, axis=-1)
    bad = np.abs(norm - 1.0) > QUAT_NORM_TOL
    if bad.any():
        t = int(np.argmax(bad))
        what = "zero quaternion" if norm[t] < 1e-8 else f"quaternion norm {norm[t]:.4g}"
        raise MotionError(
            f"{where[t]} ({field}): {what}; expected a unit quaternion "
            f"(|norm - 1| <= {QUAT_NORM_TOL})"
        )
    return q / norm[:, None]


def check_joint_limits(
    joint_pos: np.ndarray, model: mujoco.MjModel, clamp: bool, first_frame: int = 0
) -> tuple[np.ndarray, JointLimitReport]:
    """Compare (T, 29) joint positions with ``model.jnt_range[1:]``; clamp them if asked."""
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    excess = np.maximum(lo - joint_pos, joint_pos - hi)  # (T, 29), > 0 outside the range
    outside = excess > JOINT_LIMIT_TOL
    if not outside.any():
        return joint_pos, JointLimitReport()
    t, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
    report = JointLimitReport(
        num_values=int(outside.sum()),
        num_frames=int(outside.any(axis=1).sum()),
        worst_joint=g1.robot_cfg().joint_names[j],
        worst_excess=float(excess[t, j]),
        worst_frame=int(first_frame + t),
        clamped=clamp,
    )
    return (np.clip(joint_pos, lo, hi) if clamp else joint_pos), report


def _build(
    path: Path,
    name: str,
    fps: float,
    qpos: np.ndarray,
    frames: tuple[int, int],
    clamp: bool,
    tags: tuple[str, ...],
    model: mujoco.MjModel | None,
) -> ImportResult:
    """Check limits, resample (T, 36) source qpos (wxyz) to POLICY_FPS and run FK."""
    model = model or g1.load_model(copy=False)
    joint_pos, report = check_joint_limits(qpos[:, 7:], model, clamp, first_frame=frames[0])
    root_pos, root_quat = qpos[:, :3], qpos[:, 3:7]
    if not np.isclose(fps, POLICY_FPS):
        times = np.arange(len(qpos)) / fps
        root_pos, root_quat, joint_pos = resample(times, root_pos, root_quat, joint_pos, POLICY_FPS)
        if len(joint_pos) < 2:
            raise MotionError(f"{path}: frames {frames}: shorter than 2 frames at {POLICY_FPS} Hz")
    clip = clip_from_qpos(name, POLICY_FPS, root_pos, root_quat, joint_pos, model, tags=tags)
    if not report.ok:
        warnings.warn(JointLimitWarning(report.describe(str(path))), stacklevel=3)
    return ImportResult(clip=clip, source=path, source_fps=fps, frames=frames, limits=report)


def import_csv(
    path: Path,
    fps: float,
    *,
    name: str | None = None,
    start: int | None = None,
    stop: int | None = None,
    clamp: bool = False,
    tags: tuple[str, ...] = (),
    model: mujoco.MjModel | None = None,
) -> ImportResult:
    """Import a LAFAN1-style CSV recorded at ``fps``; keep source frames [start, stop)."""
    path = Path(path)
    fps = check_fps(str(path), fps)
    data, lines = read_csv(path)
    where = [f"{path}: row {r}, columns 4-7" for r in lines]
    quat = xyzw_to_wxyz(unit_quats(data[:, 3:7], where, "root quaternion xyzw"))
    frames = frame_range(str(path), len(data), start, stop)
    qpos = np.concatenate([data[:, :3], quat, data[:, 7:]], axis=1)[frames[0] : frames[1]]
    return _build(path, name or path.stem, fps, qpos, frames, clamp, tuple(tags), model)


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """Load every array of an npz file, turning read errors into MotionError."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise MotionError(f"{path}: expected an .npz archive, got a single .npy array")
            return {k: z[k] for k in z.files}
    except MotionError:
        raise
    except ValueError as e:  # object arrays need pickle, which we never allow
        raise MotionError(f"{path}: holds non-numeric (pickled) arrays: {e}") from e
    except Exception as e:  # OSError, zipfile.BadZipFile, EOFError on truncation
        raise MotionError(f"{path}: not a readable npz file ({type(e).__name__}: {e})") from e


def _npz_field(path: Path, z: dict[str, np.ndarray], key: str, tail: tuple[int | None, ...]):
    """Return ``z[key]`` as float64 after checking presence, shape (T, *tail) and finiteness."""
    if key not in z:
        raise MotionError(
            f"{path}: {key}: missing field; expected a BeyondMimic/mjlab motion npz with "
            f"{', '.join(_NPZ_REQUIRED)}"
        )
    a = z[key]
    dims = ", ".join(["T", *("B" if t is None else str(t) for t in tail)])
    ok = a.ndim == 1 + len(tail) and all(
        t is None or a.shape[i + 1] == t for i, t in enumerate(tail)
    )
    if not ok or not np.issubdtype(a.dtype, np.number):
        raise MotionError(f"{path}: {key}: expected numbers of shape ({dims}), got {a.shape}")
    a = a.astype(np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise MotionError(
            f"{path}: {key}: value {a[idx]} at index {idx} (frame {idx[0]}); expected finite"
        )
    return a


def joint_permutation(source: str, names: tuple[str, ...]) -> np.ndarray:
    """Return ``idx`` such that ``joint_pos_file[:, idx]`` is in SDK order, matched by name."""
    sdk = g1.robot_cfg().joint_names
    unknown = [n for n in names if n not in sdk]
    if unknown:
        raise MotionError(
            f"{source}: joint_names: unknown joint(s) {unknown}; expected the 29 G1 joint names "
            f"of the MJCF, such as {sdk[0]!r}"
        )
    dup = sorted({n for n in names if names.count(n) > 1})
    missing = [n for n in sdk if n not in names]
    if dup or missing:
        raise MotionError(
            f"{source}: joint_names: expected each of the 29 G1 joints once; "
            f"duplicated {dup}, missing {missing}"
        )
    return np.array([names.index(n) for n in sdk])


def _npz_joint_names(path: Path, z: dict[str, np.ndarray]) -> tuple[str, ...]:
    """Return the file's joint order: its ``joint_names`` array, else Isaac Lab's order."""
    if "joint_names" not in z:
        return ISAACLAB_JOINT_ORDER
    raw = z["joint_names"]
    if raw.ndim != 1 or raw.dtype.kind not in "US":
        raise MotionError(f"{path}: joint_names: expected a 1-D array of strings, got {raw.dtype}")
    return tuple(str(n) for n in raw)


def _npz_fps(path: Path, z: dict[str, np.ndarray]) -> float:
    """Return the frame rate stored in an npz's ``fps`` field."""
    raw = z.get("fps")
    if raw is None or raw.size != 1:
        got = "no fps field" if raw is None else f"shape {raw.shape}"
        raise MotionError(f"{path}: fps: expected one number (shape (1,)), got {got}")
    return check_fps(str(path), raw.reshape(-1)[0].item())


def read_npz_qpos(path: Path) -> tuple[float, np.ndarray]:
    """Read a BeyondMimic/mjlab npz; return its fps and (T, 36) qpos (wxyz, SDK joint order)."""
    path = Path(path)
    z = _read_npz(path)
    fps = _npz_fps(path, z)
    names = _npz_joint_names(path, z)
    raw = z.get("joint_pos")
    if raw is not None and raw.ndim == 2 and raw.shape[1] != len(names):
        raise MotionError(
            f"{path}: joint_pos: expected {len(names)} joints per frame, got {raw.shape[1]}; "
            f"is this a {raw.shape[1]}-DoF clip? Switch needs the 29-DoF G1"
        )
    joint_pos = _npz_field(path, z, "joint_pos", (len(names),))
    body_pos = _npz_field(path, z, "body_pos_w", (None, 3))
    body_quat = _npz_field(path, z, "body_quat_w", (None, 4))
    if len({len(joint_pos), len(body_pos), len(body_quat)}) != 1 or body_pos.shape[1] == 0:
        raise MotionError(
            f"{path}: joint_pos, body_pos_w, body_quat_w: expected the same number of frames "
            f"and at least one body, got {joint_pos.shape}, {body_pos.shape}, {body_quat.shape}"
        )
    if len(joint_pos) == 0:
        raise MotionError(f"{path}: joint_pos: empty, no frames")
    joint_pos = joint_pos[:, joint_permutation(str(path), names)]
    where = [f"{path}: body_quat_w[{i}, 0]" for i in range(len(body_quat))]
    quat = unit_quats(body_quat[:, 0], where, "pelvis quaternion wxyz")
    return fps, np.concatenate([body_pos[:, 0], quat, joint_pos], axis=1)


def import_npz(
    path: Path,
    *,
    name: str | None = None,
    start: int | None = None,
    stop: int | None = None,
    clamp: bool = False,
    tags: tuple[str, ...] = (),
    model: mujoco.MjModel | None = None,
) -> ImportResult:
    """Import a BeyondMimic/mjlab motion npz; keep source frames [start, stop)."""
    path = Path(path)
    fps, qpos = read_npz_qpos(path)
    frames = frame_range(str(path), len(qpos), start, stop)
    qpos = qpos[frames[0] : frames[1]]
    return _build(path, name or path.stem, fps, qpos, frames, clamp, tuple(tags), model)


def is_switch_clip(path: Path) -> bool:
    """Return True when ``path`` is an npz written by ``save_clip`` (it has a schema_version)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return isinstance(z, np.lib.npyio.NpzFile) and "schema_version" in z.files
    except Exception:
        return False


def _import_switch_clip(
    path: Path, name: str | None, start: int | None, stop: int | None, tags: tuple[str, ...]
) -> ImportResult:
    """Load a canonical clip, cut [start, stop) and rename / retag it."""
    clip = load_clip(path)
    frames = frame_range(str(path), clip.num_frames, start, stop)
    clip = clip.slice(*frames, name=name or clip.name)
    if tags:
        clip = dataclasses.replace(clip, tags=tuple(tags))
    return ImportResult(clip, Path(path), clip.fps, frames, JointLimitReport())


def import_motion(
    path: Path,
    *,
    fps: float | None = None,
    name: str | None = None,
    start: int | None = None,
    stop: int | None = None,
    clamp: bool = False,
    tags: tuple[str, ...] = (),
    model: mujoco.MjModel | None = None,
) -> ImportResult:
    """Import a .csv (needs ``fps``), a BeyondMimic .npz or a Switch clip .npz by its suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    kw = dict(name=name, start=start, stop=stop, clamp=clamp, tags=tuple(tags), model=model)
    if suffix == ".csv":
        if fps is None:
            raise MotionError(
                f"{path}: fps: required for CSV files, which do not store their frame rate "
                f"(LAFAN1 retargets are 30 Hz)"
            )
        return import_csv(path, fps, **kw)
    if suffix != ".npz":
        raise MotionError(f"{path}: unknown motion format {suffix!r}; expected .csv or .npz")
    if fps is not None:
        raise MotionError(f"{path}: fps: only for CSV files; an npz stores its own frame rate")
    if is_switch_clip(path):
        return _import_switch_clip(path, name, start, stop, tuple(tags))
    return import_npz(path, **kw)
