"""On-disk cache of the built-in library: round trip, key, corrupt and tampered entries."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from switch_app import paths
from switch_app.motion import builtin, library_cache
from switch_app.motion.builtin import builtin_library
from switch_app.motion.clip import save_clip
from switch_app.motion.library import MotionLibrary
from switch_app.motion.library_cache import (
    LibraryCacheWarning,
    cache_folder,
    read_cached,
    source_key,
    write_cached,
)

KEY = "ab" * 32


@pytest.fixture(scope="module")
def library() -> MotionLibrary:
    return builtin_library()


@pytest.fixture
def entry(tmp_path, library):
    folder = cache_folder("builtin", KEY, tmp_path)
    assert write_cached(folder, KEY, library)
    return folder


def test_round_trip_gives_the_same_library(entry, library):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = read_cached(entry, KEY)
    assert back is not None and back.name == "builtin"
    assert back.skill_names == library.skill_names
    assert back.content_hash() == library.content_hash()


def test_a_missing_entry_is_none_without_a_warning(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_cached(tmp_path / "builtin-motions-0", KEY) is None


def test_an_entry_of_another_key_is_not_trusted(entry):
    with pytest.warns(LibraryCacheWarning, match="origin: expected"):
        assert read_cached(entry, "cd" * 32) is None


def test_a_truncated_clip_is_detected(entry):
    path = entry / "get_up.npz"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.warns(LibraryCacheWarning, match="get_up"):
        assert read_cached(entry, KEY) is None


def test_a_clip_replaced_by_another_valid_one_is_detected(entry, library):
    clip = library["walk"]
    joint_pos = clip.joint_pos.copy()
    joint_pos[10, 3] += 0.01
    tampered = dataclasses.replace(clip, joint_pos=joint_pos)
    save_clip(tampered, entry / "walk.npz")
    with pytest.warns(LibraryCacheWarning, match=r"skills\.\w+\.origin: expected"):
        assert read_cached(entry, KEY) is None


def test_a_skill_dropped_from_the_manifest_is_detected(entry):
    toml = entry / "library.toml"
    text = toml.read_text()
    head, _, rest = text.partition("\n[[skills]]\n")
    toml.write_text(head + "\n[[skills]]\n" + rest.split("\n[[skills]]\n", 1)[1])  # no stand
    with pytest.warns(LibraryCacheWarning, match=r"skills\.walk\.origin: expected"):
        assert read_cached(entry, KEY) is None


def test_the_key_covers_every_source_byte(tmp_path):
    files = [tmp_path / "a.py", tmp_path / "b.toml"]
    files[0].write_text("RISE_TIME = 3.0\n")
    files[1].write_text("kp = 1\n")
    key = source_key("builtin", files)
    assert source_key("builtin", files) == key
    assert source_key("other", files) != key
    files[0].write_text("RISE_TIME = 4.0\n")
    assert source_key("builtin", files) != key
    defaults = library_cache.source_files()
    assert paths.REPO_ROOT / "switch_app" / "motion" / "builtin.py" in defaults
    assert paths.G1_DIR / "g1.toml" in defaults and defaults[-1].suffix == ".xml"


def test_a_new_entry_replaces_older_ones_of_its_name_only(tmp_path, library, entry):
    other = tmp_path / "lafan-motions-0123456789abcdef"
    other.mkdir()
    newer = cache_folder("builtin", "ef" * 32, tmp_path)
    assert write_cached(newer, "ef" * 32, library)
    assert newer.is_dir() and not entry.exists() and other.is_dir()


def test_an_unwritable_cache_warns_and_goes_on(tmp_path, library):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("x")
    with pytest.warns(LibraryCacheWarning, match="not cached"):
        assert not write_cached(blocker / "builtin-motions-0", KEY, library)


def test_builtin_library_builds_once_then_reads_the_cache(tmp_path, monkeypatch, library):
    builds = []

    def fake_build(name: str) -> MotionLibrary:
        builds.append(1)
        return library

    monkeypatch.setattr(paths, "GRAPH_CACHE_DIR", tmp_path)
    monkeypatch.setattr(builtin, "build_builtin_library", fake_build)
    first = builtin._shared_library.__wrapped__("builtin")  # past the per-process memo
    second = builtin._shared_library.__wrapped__("builtin")
    assert len(builds) == 1
    assert [p.name for p in tmp_path.iterdir()] == [
        cache_folder("builtin", source_key("builtin")).name
    ]
    assert second.content_hash() == first.content_hash() == library.content_hash()
    assert not np.asarray(second["get_up"].joint_pos).flags.writeable
