"""graph_cache/: hit, miss, corruption (truncated, foreign, stale, checksum), content keys."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from conftest import make_synthetic_clip

from switch_app.graph import GraphCacheWarning, GraphCfg, graph_key, load_graph, load_or_build
from switch_app.graph import cache as cache_mod
from switch_app.graph.cache import GraphCacheError, cache_path, save_graph
from switch_app.motion.library import MotionLibrary


@pytest.fixture(scope="module")
def library():
    clips = (make_synthetic_clip("a", 12, 0.0), make_synthetic_clip("b", 10, 2.0))
    return MotionLibrary("synthetic", clips)


def _no_build(*args, **kwargs):
    raise AssertionError("graph was rebuilt although the cache should have hit")


def test_miss_then_hit_round_trips(library, tmp_path, monkeypatch):
    g, path, hit = load_or_build(library, GraphCfg(), tmp_path)
    assert not hit and path.exists() and path.name.startswith("synthetic-")
    assert not list(tmp_path.glob(".*.tmp"))  # the temp file was renamed away
    monkeypatch.setattr(cache_mod, "build_graph", _no_build)
    g2, path2, hit2 = load_or_build(library, GraphCfg(), tmp_path)
    assert hit2 and path2 == path and g2.key == g.key == graph_key(library, GraphCfg())
    for name in (
        "skill_offsets",
        "features",
        "trans_src",
        "trans_dst",
        "trans_distance",
        "trans_num_buffers",
    ):
        np.testing.assert_array_equal(getattr(g2, name), getattr(g, name))
    assert g2.cfg == g.cfg and g2.skill_names == g.skill_names
    np.load(path, allow_pickle=False)  # readable without pickle


def test_key_depends_on_content_and_cfg_only(library, tmp_path):
    same = MotionLibrary(
        "synthetic",
        tuple(
            make_synthetic_clip(c.name, c.num_frames, p)
            for c, p in zip(library.clips, (0.0, 2.0), strict=True)
        ),
    )
    assert graph_key(same, GraphCfg()) == graph_key(library, GraphCfg())
    assert graph_key(library, GraphCfg(source_stride=2)) != graph_key(library, GraphCfg())
    changed = MotionLibrary("synthetic", (library.clips[0], make_synthetic_clip("b", 10, 2.1)))
    assert graph_key(changed, GraphCfg()) != graph_key(library, GraphCfg())
    _, p1, _ = load_or_build(library, GraphCfg(), tmp_path)
    _, p2, hit = load_or_build(library, GraphCfg(source_stride=2), tmp_path)
    assert p1 != p2 and not hit


def _assert_rebuilt(library, tmp_path, match):
    with pytest.warns(GraphCacheWarning, match=match):
        g, path, hit = load_or_build(library, GraphCfg(), tmp_path)
    assert not hit
    assert load_graph(path, expected_key=g.key).num_frames == 22  # repaired on disk


def test_truncated_file_is_rebuilt(library, tmp_path):
    _, path, _ = load_or_build(library, GraphCfg(), tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    _assert_rebuilt(library, tmp_path, "unreadable")


def test_foreign_file_is_rebuilt(library, tmp_path):
    path = cache_path(library.name, graph_key(library, GraphCfg()), tmp_path)
    np.savez(path, x=np.arange(3))
    _assert_rebuilt(library, tmp_path, "not a Switch graph")


def test_stale_key_is_rebuilt(library, tmp_path):
    g, path, _ = load_or_build(library, GraphCfg(), tmp_path)
    import dataclasses

    save_graph(dataclasses.replace(g, key="0" * 64), path)
    _assert_rebuilt(library, tmp_path, "stale")


def test_checksum_mismatch_is_rebuilt(library, tmp_path):
    _, path, _ = load_or_build(library, GraphCfg(), tmp_path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["trans_distance"] = arrays["trans_distance"] + 1.0
    np.savez(path, **arrays)
    _assert_rebuilt(library, tmp_path, "checksum")


def test_load_graph_raises_on_bad_format(library, tmp_path):
    g, path, _ = load_or_build(library, GraphCfg(), tmp_path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta["format_version"] = 999
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    with pytest.raises(GraphCacheError, match="format"):
        load_graph(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_or_build(library, GraphCfg(), tmp_path, rebuild=True)  # rebuild: no warning
    assert load_graph(path).key == g.key
