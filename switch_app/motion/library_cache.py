"""On-disk cache of a library built in code (layer: motion).

The built-in library's IK takes ~15 s, which every process that needs it (``switch-app``,
each evaluation worker, each training run) paid again. Its frames are a pure function of
the code that authors them, the robot it is authored for and the numerical libraries, so
the cache key hashes exactly those: every ``.py`` file of ``switch_app/motion`` and
``switch_app/robot``, ``robots/g1/g1.toml``, the G1 MJCF, and the mujoco and numpy versions.
Editing a keyframe, an IK weight or the robot's configuration misses the cache; nothing
else can reach the frames.

A cache entry is a library folder (``save_library``: ``library.toml`` + one npz per skill,
written to a temporary sibling and renamed), ``graph_cache/<name>-motions-<key[:16]>/``.
Each skill's ``origin`` records the full key and the library's and the clip's content
hashes, which a read checks: a truncated, foreign or tampered entry, or one with a skill
dropped from its manifest, is reported and rebuilt, never trusted.
Caches are never committed (``.gitignore``: ``graph_cache/*``).
"""

from __future__ import annotations

import hashlib
import shutil
import warnings
from collections.abc import Iterable
from pathlib import Path

import mujoco
import numpy as np

from switch_app import paths
from switch_app.motion.clip import MotionError
from switch_app.motion.library import MotionLibrary
from switch_app.motion.manifest import MANIFEST_NAME, library_of, read_manifest, save_library
from switch_app.robot import g1

CACHE_FORMAT = 1
"""Bump when the entry's layout changes."""


class LibraryCacheWarning(UserWarning):
    """A cached library could not be used (corrupt, foreign or unwritable); it is rebuilt."""


def source_files() -> list[Path]:
    """Return the files a library built in code depends on, in a fixed order."""
    package = Path(__file__).resolve().parent.parent
    files = sorted((package / "motion").glob("*.py")) + sorted((package / "robot").glob("*.py"))
    cfg = g1.robot_cfg()
    return [*files, g1.CONFIG_PATH, cfg.mjcf_path]


def source_key(name: str, files: Iterable[Path] | None = None) -> str:
    """Return the sha256 key of library ``name`` built by ``files`` (default: source_files())."""
    h = hashlib.sha256()
    h.update(f"{name}|{CACHE_FORMAT}|mujoco {mujoco.__version__}|numpy {np.__version__}".encode())
    for path in source_files() if files is None else files:
        data = Path(path).read_bytes()
        h.update(f"|{Path(path).name}|{len(data)}|".encode())
        h.update(data)
    return h.hexdigest()


def cache_folder(name: str, key: str, root: Path | None = None) -> Path:
    """Return the folder of the cache entry for library ``name`` under ``key``."""
    return (paths.GRAPH_CACHE_DIR if root is None else Path(root)) / f"{name}-motions-{key[:16]}"


def _origin(key: str, library_hash: str, clip_hash: str) -> str:
    return f"built in code; source key {key}; library sha256 {library_hash}; skill {clip_hash}"


def read_cached(folder: Path, key: str) -> MotionLibrary | None:
    """Return the library cached in ``folder`` for ``key``, or None (missing or not valid).

    A folder that exists but does not hold that key's library intact warns
    (``LibraryCacheWarning``) and returns None.
    """
    folder = Path(folder)
    if not (folder / MANIFEST_NAME).is_file():
        return None
    try:
        manifest = read_manifest(folder / MANIFEST_NAME)  # read once: origins and skills
        library = library_of(manifest)
        library_hash = library.content_hash()  # a skill dropped from the manifest changes it
        for entry, clip in zip(manifest.skills, library.clips, strict=True):
            expected = _origin(key, library_hash, clip.content_hash())
            if entry.origin != expected:
                raise MotionError(
                    f"{folder / MANIFEST_NAME}: skills.{entry.name}.origin: expected "
                    f"'{expected}', got '{entry.origin}'"
                )
    except (MotionError, OSError, ValueError) as e:
        warnings.warn(f"rebuilding library: {e}", LibraryCacheWarning, stacklevel=2)
        return None
    return library


def write_cached(folder: Path, key: str, library: MotionLibrary) -> bool:
    """Write ``library`` to ``folder`` atomically for ``key``; drop older entries of its name.

    Returns False (with a ``LibraryCacheWarning``) where the folder cannot be written: the
    caller goes on with the library it built.
    """
    folder = Path(folder)
    library_hash = library.content_hash()
    origins = [_origin(key, library_hash, clip.content_hash()) for clip in library.clips]
    try:
        save_library(folder, library.clips, name=library.name, origins=origins, overwrite=True)
    except (MotionError, OSError) as e:
        warnings.warn(f"library not cached: {e}", LibraryCacheWarning, stacklevel=2)
        return False
    for old in folder.parent.glob(f"{library.name}-motions-*"):
        if old != folder and old.is_dir():
            shutil.rmtree(old, ignore_errors=True)
    return True
