"""Skill library manifests (``library.toml``): read, write and load a library (layer: motion).

A library folder holds a ``library.toml`` and the files its skills point to::

    name = "kicks"                  # optional; defaults to the folder name

    [[skills]]
    name = "front_kick"             # required, unique
    source = "front_kick.npz"       # required, relative to the manifest: a Switch clip npz,
                                    #   a LAFAN1-style .csv or a BeyondMimic/mjlab .npz
    start = 120                     # optional, first source frame (default 0)
    stop = 480                      # optional, one past the last source frame (default: end)
    fps = 120                       # required for .csv sources only, Hz
    tags = ["kick", "upper_body"]   # optional
    clamp = false                   # optional: clamp joints into their limits (raw sources)
    origin = "G1_front_kick.csv frames [0, 2749) at 120 Hz"   # optional, informational

``switch motions import`` writes such a folder with one canonical clip npz per skill.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from switch_app.motion.clip import MotionClip, MotionError, save_clip
from switch_app.motion.io import import_motion
from switch_app.motion.library import MotionLibrary

MANIFEST_NAME = "library.toml"
BUILTIN = "builtin"
BUILTIN_NAMES = (BUILTIN, "builtin-roll")
"""Libraries built in code (``motion.builtin.BUILTIN_SKILLS``), loaded by name."""
_TOP_KEYS = {"name", "skills"}
_SKILL_KEYS = {"name", "source", "start", "stop", "fps", "tags", "clamp", "origin"}
_FILE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


@dataclass(frozen=True)
class SkillEntry:
    """One ``[[skills]]`` table of a manifest."""

    name: str
    """Skill name, unique in the library."""
    source: str
    """Motion file, relative to the manifest."""
    start: int | None = None
    """First source frame, or None for 0."""
    stop: int | None = None
    """One past the last source frame, or None for the end."""
    fps: float | None = None
    """Source frame rate, Hz (CSV sources only)."""
    tags: tuple[str, ...] = ()
    """Labels; empty keeps a Switch clip's own tags."""
    clamp: bool = False
    """Clamp joint positions into the joint limits (raw sources)."""
    origin: str | None = None
    """Where the skill came from (informational)."""


@dataclass(frozen=True)
class Manifest:
    """A parsed ``library.toml``."""

    path: Path
    """The manifest file."""
    name: str
    """Library name."""
    skills: tuple[SkillEntry, ...]
    """Skills in library order."""


def _expect(ok: bool, where: str, field: str, expected: str, got: object) -> None:
    """Raise MotionError ``<where>.<field>: expected ..., got ...`` unless ``ok``."""
    if not ok:
        raise MotionError(f"{where}.{field}: expected {expected}, got {got!r}")


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _parse_skill(where: str, raw: object) -> SkillEntry:
    """Check one ``[[skills]]`` table and return it as a SkillEntry."""
    if not isinstance(raw, dict):
        raise MotionError(f"{where}: expected a table, got {raw!r}")
    unknown = sorted(set(raw) - _SKILL_KEYS)
    if unknown:
        raise MotionError(f"{where}.{unknown[0]}: unknown key; expected {sorted(_SKILL_KEYS)}")
    for key in ("name", "source"):
        v = raw.get(key)
        _expect(isinstance(v, str) and v.strip() != "", where, key, "a non-empty string", v)
    for key in ("start", "stop"):
        v = raw.get(key)
        _expect(v is None or (_is_int(v) and v >= 0), where, key, "an integer >= 0", v)
    fps = raw.get("fps")
    ok_fps = fps is None or (isinstance(fps, int | float) and not isinstance(fps, bool) and fps > 0)
    _expect(ok_fps, where, "fps", "a positive number (Hz)", fps)
    tags = raw.get("tags", [])
    ok_tags = isinstance(tags, list) and all(isinstance(t, str) for t in tags)
    _expect(ok_tags, where, "tags", "a list of strings", tags)
    _expect(
        isinstance(raw.get("clamp", False), bool), where, "clamp", "true or false", raw.get("clamp")
    )
    origin = raw.get("origin")
    _expect(origin is None or isinstance(origin, str), where, "origin", "a string", origin)
    return SkillEntry(
        name=raw["name"],
        source=raw["source"],
        start=raw.get("start"),
        stop=raw.get("stop"),
        fps=None if fps is None else float(fps),
        tags=tuple(tags),
        clamp=raw.get("clamp", False),
        origin=origin,
    )


def read_manifest(path: Path) -> Manifest:
    """Parse and check a ``library.toml``; errors name the file and the field."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except OSError as e:
        raise MotionError(f"{path}: cannot read manifest ({e})") from e
    except tomllib.TOMLDecodeError as e:
        raise MotionError(f"{path}: not valid TOML ({e})") from e
    unknown = sorted(set(raw) - _TOP_KEYS)
    if unknown:
        raise MotionError(f"{path}: {unknown[0]}: unknown key; expected {sorted(_TOP_KEYS)}")
    name = raw.get("name", path.parent.name)
    _expect(isinstance(name, str) and name != "", str(path), "name", "a non-empty string", name)
    skills = raw.get("skills")
    if not isinstance(skills, list) or not skills:
        raise MotionError(f"{path}: skills: expected at least one [[skills]] table")
    entries = tuple(_parse_skill(f"{path}: skills[{i}]", s) for i, s in enumerate(skills))
    names = [e.name for e in entries]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise MotionError(f"{path}: skills.name: expected unique names, {dup} appear twice")
    return Manifest(path=path, name=name, skills=entries)


def load_skill(manifest: Manifest, index: int) -> MotionClip:
    """Load skill ``index`` of a manifest from its source file."""
    entry = manifest.skills[index]
    where = f"{manifest.path}: skills[{index}] ({entry.name})"
    src = manifest.path.parent / entry.source
    if not src.is_file():
        raise MotionError(f"{where}.source: file not found: {src}")
    if entry.fps is not None and src.suffix.lower() != ".csv":
        raise MotionError(f"{where}.fps: only for .csv sources; {src.name} stores its frame rate")
    if entry.fps is None and src.suffix.lower() == ".csv":
        raise MotionError(f"{where}.fps: required for .csv sources (the file has no frame rate)")
    try:
        result = import_motion(
            src,
            fps=entry.fps,
            name=entry.name,
            start=entry.start,
            stop=entry.stop,
            clamp=entry.clamp,
            tags=entry.tags,
        )
    except MotionError as e:
        raise MotionError(f"{where}: {e}") from e
    return result.clip


def _load_builtin(name: str = BUILTIN) -> MotionLibrary:
    """Return a built-in skill library, loaded once per process (``builtin_library``).

    Imported lazily: it lives in its own module.
    """
    try:
        from switch_app.motion.builtin import builtin_library
    except ImportError as e:
        raise MotionError(f"library {name!r}: not available ({e})") from e
    return builtin_library(name)


def manifest_path(path: Path) -> Path:
    """Return the manifest of a library folder, or ``path`` itself when it is a .toml file."""
    path = Path(path)
    if path.is_dir():
        return path / MANIFEST_NAME
    if path.suffix == ".toml":
        return path
    raise MotionError(
        f"{path}: not a motion library; expected one of {', '.join(BUILTIN_NAMES)}, a folder "
        f"with a {MANIFEST_NAME} "
        f"or a .toml manifest"
    )


def load_library(path_or_name: str | Path) -> MotionLibrary:
    """Load a built-in library by name (``BUILTIN_NAMES``), a library folder or a manifest."""
    if str(path_or_name) in BUILTIN_NAMES:
        return _load_builtin(str(path_or_name))
    path = manifest_path(Path(path_or_name))
    if not path.is_file():
        raise MotionError(f"{path}: manifest not found; create it with `switch motions import`")
    return library_of(read_manifest(path))


def library_of(manifest: Manifest) -> MotionLibrary:
    """Load every skill of a parsed manifest, in its order, as a MotionLibrary."""
    clips = tuple(load_skill(manifest, i) for i in range(len(manifest.skills)))
    try:
        return MotionLibrary(name=manifest.name, clips=clips)
    except MotionError as e:
        raise MotionError(f"{manifest.path}: {e}") from e


def manifest_text(manifest_name: str, skills: Sequence[SkillEntry]) -> str:
    """Return the TOML text of a manifest (JSON string escapes are valid TOML)."""
    out = ["# Switch motion library, written by `switch motions import`.\n"]
    out.append(f"name = {json.dumps(manifest_name)}\n")
    for s in skills:
        out.append("\n[[skills]]\n")
        out.append(f"name = {json.dumps(s.name)}\nsource = {json.dumps(s.source)}\n")
        for key in ("start", "stop", "fps"):
            if getattr(s, key) is not None:
                out.append(f"{key} = {getattr(s, key)!r}\n")
        out.append(f"tags = {json.dumps(list(s.tags))}\n")
        if s.clamp:
            out.append("clamp = true\n")
        if s.origin is not None:
            out.append(f"origin = {json.dumps(s.origin)}\n")
    return "".join(out)


def safe_skill_name(text: str) -> str:
    """Turn a file stem into a skill name usable as a file name (``a b/c`` -> ``a_b_c``)."""
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("._-")
    return name or "skill"


def check_out_folder(folder: Path, overwrite: bool) -> None:
    """Refuse to replace a non-empty folder unless ``overwrite``."""
    if folder.exists() and not folder.is_dir():
        raise MotionError(f"{folder}: exists and is not a folder")
    if folder.is_dir() and any(folder.iterdir()) and not overwrite:
        raise MotionError(f"{folder}: folder is not empty; pass overwrite=True (--overwrite)")


def save_library(
    folder: Path,
    clips: Sequence[MotionClip],
    *,
    name: str | None = None,
    origins: Sequence[str | None] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write clips as ``<skill>.npz`` + ``library.toml`` into ``folder`` atomically.

    Everything is written to a temporary sibling folder first, which then replaces ``folder``
    (a non-empty one only when ``overwrite``). Returns the manifest path.
    """
    folder = Path(folder)
    check_out_folder(folder, overwrite)
    for clip in clips:
        if not _FILE_NAME.fullmatch(clip.name):
            raise MotionError(
                f"{folder}: skill name {clip.name!r}: expected letters, digits, '_', '-' or '.' "
                f"(it becomes a file name); see safe_skill_name()"
            )
    MotionLibrary(name=name or folder.name, clips=tuple(clips))  # unique names, same fps
    origins = list(origins) if origins is not None else [None] * len(clips)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".tmp"))
    try:
        entries = []
        for clip, origin in zip(clips, origins, strict=True):
            save_clip(clip, tmp / f"{clip.name}.npz")
            entries.append(SkillEntry(clip.name, f"{clip.name}.npz", tags=clip.tags, origin=origin))
        (tmp / MANIFEST_NAME).write_text(manifest_text(name or folder.name, entries))
        _replace_folder(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder / MANIFEST_NAME


def _replace_folder(new: Path, folder: Path) -> None:
    """Move ``new`` to ``folder``, replacing it; the old one is removed only afterwards."""
    if not folder.exists():
        os.replace(new, folder)
        return
    old = folder.with_name(f".{folder.name}.old.{os.getpid()}")
    os.replace(folder, old)
    try:
        os.replace(new, folder)
    except BaseException:
        if folder.exists():  # another writer's folder took the place meanwhile: keep it
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(old, folder)
        raise
    shutil.rmtree(old, ignore_errors=True)
