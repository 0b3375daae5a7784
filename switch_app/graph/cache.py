"""Skill-graph cache in graph_cache/: content-keyed, atomic, verified npz files (layer: graph).

File: ``<cache_dir>/<library name>-<key[:16]>.npz`` (uncompressed, no pickle). The key is a
sha256 over the graph format version, the library's content hash (clip data only: no file
names or mtimes) and the canonical JSON of the GraphCfg. Inside, ``meta`` holds the full key,
the cfg and a sha256 checksum of every stored array; a file that cannot be read (truncated),
lacks ``meta`` (foreign), carries another key (stale) or fails the checksum (corrupt) is
rebuilt with a warning. Writes go to a temp file in the same folder and ``os.replace``.
"""

from __future__ import annotations

import hashlib
import json
import re
import warnings
from pathlib import Path

import numpy as np

from switch_app import paths
from switch_app.atomic import array_checksum, atomic_write
from switch_app.graph.build import build_graph
from switch_app.graph.config import GraphCfg
from switch_app.graph.skill_graph import SkillGraph
from switch_app.motion.library import MotionLibrary

FORMAT_VERSION = 4
"""Bump when the stored arrays or their meaning change: old files then miss (2: the lying-safe
heading of ``features.yaw_from_quat_wxyz``; 3: ``trans_height_gap``; 4: ``trans_vz_gap``)."""

_ARRAYS = (
    "skill_offsets",
    "features",
    "trans_src",
    "trans_dst",
    "trans_distance",
    "trans_num_buffers",
    "trans_height_gap",
    "trans_vz_gap",
)


class GraphCacheWarning(UserWarning):
    """A cached graph was unusable (truncated, foreign, stale or corrupt) and is rebuilt."""


def graph_key(library: MotionLibrary, cfg: GraphCfg) -> str:
    """Return the cache key: sha256(format version, library content hash, cfg JSON)."""
    h = hashlib.sha256()
    h.update(f"switch-skill-graph/{FORMAT_VERSION}\n".encode())
    h.update(library.content_hash().encode())
    h.update(cfg.to_json().encode())
    return h.hexdigest()


def cache_path(library_name: str, key: str, cache_dir: Path) -> Path:
    """Return the cache file for a library name and key (name reduced to [A-Za-z0-9_.-])."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", library_name) or "library"
    return Path(cache_dir) / f"{safe}-{key[:16]}.npz"


def _checksum(arrays: dict[str, np.ndarray]) -> str:
    return array_checksum({name: arrays[name] for name in _ARRAYS})


def save_graph(graph: SkillGraph, path: Path) -> None:
    """Write a graph to ``path`` atomically (temp file in the same folder + os.replace)."""
    path = Path(path)
    arrays = {name: getattr(graph, name) for name in _ARRAYS}
    meta = {
        "format_version": FORMAT_VERSION,
        "key": graph.key,
        "library_name": graph.library_name,
        "skill_names": list(graph.skill_names),
        "cfg": graph.cfg.to_json(),
        "checksum": _checksum(arrays),
    }
    with atomic_write(path) as fh:
        np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)


class GraphCacheError(ValueError):
    """A cache file is unusable; the message says why."""


def load_graph(path: Path, expected_key: str | None = None) -> SkillGraph:
    """Read and verify a cached graph; raise GraphCacheError when unusable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z.files:
                raise GraphCacheError(f"{path}: no 'meta' entry: not a Switch graph file")
            meta = json.loads(str(z["meta"]))
            arrays = {name: z[name] for name in _ARRAYS}
    except GraphCacheError:
        raise
    except Exception as e:  # BadZipFile, EOFError, KeyError, ValueError on truncation
        raise GraphCacheError(f"{path}: unreadable ({type(e).__name__}: {e})") from e
    if meta.get("format_version") != FORMAT_VERSION:
        raise GraphCacheError(f"{path}: format {meta.get('format_version')} != {FORMAT_VERSION}")
    if expected_key is not None and meta.get("key") != expected_key:
        raise GraphCacheError(f"{path}: stale: key {str(meta.get('key'))[:16]}... != expected")
    if meta.get("checksum") != _checksum(arrays):
        raise GraphCacheError(f"{path}: checksum mismatch (corrupt file)")
    return SkillGraph(
        skill_names=tuple(meta["skill_names"]),
        cfg=GraphCfg.from_json(meta["cfg"]),
        key=meta["key"],
        library_name=meta["library_name"],
        **arrays,
    )


def load_or_build(
    library: MotionLibrary,
    cfg: GraphCfg | None = None,
    cache_dir: Path | None = None,
    rebuild: bool = False,
) -> tuple[SkillGraph, Path, bool]:
    """Return (graph, cache file, hit): the cached graph if valid, else build and write it.

    ``cache_dir`` defaults to the repository's graph_cache/. An unusable file is reported with
    a :class:`GraphCacheWarning` and replaced.
    """
    cfg = GraphCfg() if cfg is None else cfg
    key = graph_key(library, cfg)
    path = cache_path(library.name, key, paths.GRAPH_CACHE_DIR if cache_dir is None else cache_dir)
    if path.exists() and not rebuild:
        try:
            return load_graph(path, expected_key=key), path, True
        except GraphCacheError as e:
            warnings.warn(f"rebuilding skill graph: {e}", GraphCacheWarning, stacklevel=2)
    graph = build_graph(library, cfg, key=key)
    save_graph(graph, path)
    return graph, path, False
