"""Library manifests: parsing errors name file and field; folders load and save atomically."""

from __future__ import annotations

import dataclasses
import os
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from switch_app.motion import manifest
from switch_app.motion.clip import MotionError, save_clip
from switch_app.motion.kinematics import wxyz_to_xyzw
from switch_app.motion.library import MotionLibrary


def write_csv(path, clip):
    rows = clip.qpos()
    rows[:, 3:7] = wxyz_to_xyzw(rows[:, 3:7])
    np.savetxt(path, rows, delimiter=",", fmt="%.6f")


@pytest.fixture
def lib_dir(tmp_path, synthetic_clip):
    """A folder with a Switch clip, a raw CSV at 50 Hz and a manifest naming both."""
    save_clip(synthetic_clip, tmp_path / "wave.npz")
    write_csv(tmp_path / "raw.csv", synthetic_clip)
    (tmp_path / "library.toml").write_text(
        'name = "tiny"\n'
        '[[skills]]\nname = "wave"\nsource = "wave.npz"\ntags = ["arms"]\n'
        '[[skills]]\nname = "half"\nsource = "raw.csv"\nfps = 50\nstart = 2\nstop = 12\n'
    )
    return tmp_path


def test_folder_loads_in_manifest_order(lib_dir, synthetic_clip):
    lib = manifest.load_library(lib_dir)
    assert lib.name == "tiny" and lib.skill_names == ("wave", "half")
    assert lib["wave"].tags == ("arms",) and lib["half"].num_frames == 10
    np.testing.assert_allclose(lib["half"].joint_pos, synthetic_clip.joint_pos[2:12], atol=1e-6)
    assert manifest.load_library(lib_dir / "library.toml").content_hash() == lib.content_hash()


def _write(tmp_path, text):
    (tmp_path / "library.toml").write_text(text)
    return tmp_path


@pytest.mark.parametrize(
    "text, match",
    [
        ('name = "x"\n', r"skills: expected at least one \[\[skills\]\] table"),
        ('title = "x"\n', r"title: unknown key"),
        (
            '[[skills]]\nname = "a"\nsource = "wave.npz"\nstrat = 3\n',
            r"skills\[0\]\.strat: unknown",
        ),
        ('[[skills]]\nsource = "wave.npz"\n', r"skills\[0\]\.name: expected a non-empty string"),
        ('[[skills]]\nname = "a"\nsource = "wave.npz"\nstart = -1\n', r"\.start: expected an int"),
        ('[[skills]]\nname = "a"\nsource = "wave.npz"\nfps = 0\n', r"\.fps: expected a positive"),
        ('[[skills]]\nname = "a"\nsource = "wave.npz"\ntags = "x"\n', r"\.tags: expected a list"),
        ("[[skills]\n", r"not valid TOML"),
    ],
)
def test_manifest_errors_name_file_and_field(lib_dir, text, match):
    _write(lib_dir, text)
    with pytest.raises(MotionError, match=match) as e:
        manifest.load_library(lib_dir)
    assert str(lib_dir / "library.toml") in str(e.value)


@pytest.mark.parametrize(
    "skill, match",
    [
        ('name = "a"\nsource = "gone.npz"', r"skills\[0\] \(a\)\.source: file not found"),
        ('name = "a"\nsource = "raw.csv"', r"skills\[0\] \(a\)\.fps: required for \.csv"),
        ('name = "a"\nsource = "wave.npz"\nfps = 30', r"\.fps: only for \.csv sources"),
        ('name = "a"\nsource = "wave.npz"\nstop = 999', r"skills\[0\] \(a\): .*out of bounds"),
    ],
)
def test_skill_source_errors(lib_dir, skill, match):
    _write(lib_dir, f"[[skills]]\n{skill}\n")
    with pytest.raises(MotionError, match=match):
        manifest.load_library(lib_dir)


def test_duplicate_skill_names(lib_dir):
    _write(lib_dir, '[[skills]]\nname = "a"\nsource = "wave.npz"\n' * 2)
    with pytest.raises(MotionError, match=r"skills\.name: expected unique names, \['a'\]"):
        manifest.load_library(lib_dir)


def test_not_a_library(tmp_path):
    with pytest.raises(MotionError, match="manifest not found"):
        manifest.load_library(tmp_path)
    with pytest.raises(MotionError, match="not a motion library; expected one of builtin, "):
        manifest.load_library(tmp_path / "walk.csv")


def test_builtin_is_imported_lazily(monkeypatch, synthetic_clip):
    fake = types.ModuleType("switch_app.motion.builtin")
    fake.builtin_library = lambda name: MotionLibrary(name, (synthetic_clip,))
    monkeypatch.setitem(sys.modules, "switch_app.motion.builtin", fake)
    assert manifest.load_library("builtin").skill_names == ("synthetic",)


def test_save_library_round_trip(tmp_path, synthetic_clip):
    path = manifest.save_library(tmp_path / "lib", [synthetic_clip], origins=["test"])
    assert sorted(p.name for p in (tmp_path / "lib").iterdir()) == ["library.toml", "synthetic.npz"]
    assert manifest.read_manifest(path).skills[0].origin == "test"
    loaded = manifest.load_library(tmp_path / "lib")
    assert loaded["synthetic"].content_hash() == synthetic_clip.content_hash()


def test_save_library_refuses_non_empty_folder(tmp_path, synthetic_clip):
    out = tmp_path / "lib"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(MotionError, match="folder is not empty"):
        manifest.save_library(out, [synthetic_clip])
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    manifest.save_library(out, [synthetic_clip], overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == ["library.toml", "synthetic.npz"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib"]  # no temp folders left


def test_save_library_rejects_unsafe_names(tmp_path, synthetic_clip):
    bad = dataclasses.replace(synthetic_clip, name="../escape")
    with pytest.raises(MotionError, match="skill name '../escape'"):
        manifest.save_library(tmp_path / "lib", [bad])
    assert list(tmp_path.iterdir()) == []
    assert manifest.safe_skill_name("G1 Take/102.bvh") == "G1_Take_102.bvh"


def test_a_writer_that_loses_a_race_leaves_no_old_folder(tmp_path, synthetic_clip, monkeypatch):
    """Two writers replacing one folder: the one whose rename fails keeps the other's folder
    and removes the copy it moved aside (it was left as ``.<name>.old.<pid>``)."""
    folder = tmp_path / "lib"
    manifest.save_library(folder, [synthetic_clip])
    real_replace = os.replace

    def racing_replace(src, dst):
        if Path(dst) == folder and ".tmp" in Path(src).name:  # the other writer lands first
            manifest.shutil.copytree(tmp_path / f".lib.old.{os.getpid()}", folder)
            raise OSError(39, "Directory not empty")
        real_replace(src, dst)

    monkeypatch.setattr(manifest.os, "replace", racing_replace)
    with pytest.raises(OSError, match="not empty"):
        manifest.save_library(folder, [synthetic_clip], overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib"]
    assert manifest.load_library(folder).skill_names == ("synthetic",)
