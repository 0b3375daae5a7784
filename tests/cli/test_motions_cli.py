"""Smoke tests for ``switch motions list`` / ``import`` and the ``switch`` entry point."""

from __future__ import annotations

import json

import numpy as np
import pytest

from switch_app.cli import main as switch
from switch_app.cli.motions import ImportConfig, ListConfig, run_import, run_list
from switch_app.motion.clip import MotionError
from switch_app.motion.kinematics import wxyz_to_xyzw
from switch_app.motion.manifest import load_library, save_library


def write_csv(path, clip, columns=36):
    rows = clip.qpos()
    rows[:, 3:7] = wxyz_to_xyzw(rows[:, 3:7])
    np.savetxt(path, rows[:, :columns], delimiter=",", fmt="%.6f")
    return path


@pytest.fixture
def tiny_lib(tmp_path, synthetic_clip):
    save_library(tmp_path / "lib", [synthetic_clip])
    return tmp_path / "lib"


def test_list_json(tiny_lib, capsys):
    run_list(ListConfig(lib=str(tiny_lib), json=True))
    out = json.loads(capsys.readouterr().out)
    assert out["name"] == "lib" and out["num_skills"] == 1 and out["fps"] == 50.0
    assert out["skills"] == [
        {"name": "synthetic", "frames": 20, "duration_s": 0.38, "fps": 50.0, "tags": []}
    ]


def test_list_table(tiny_lib, capsys):
    run_list(ListConfig(lib=str(tiny_lib)))
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("library 'lib': 1 skills")
    assert lines[1].split() == ["skill", "frames", "duration", "[s]", "fps", "tags"]
    assert lines[2].split() == ["synthetic", "20", "0.38", "50"]


def test_import_small_csv(tmp_path, synthetic_clip):
    src = write_csv(tmp_path / "wave.csv", synthetic_clip)
    cfg = ImportConfig(src=(src,), out=tmp_path / "out", fps=50.0, name="w", tags=("arms",))
    manifest = run_import(cfg)
    assert manifest == tmp_path / "out" / "library.toml"
    lib = load_library(tmp_path / "out")
    assert lib.skill_names == ("w",) and lib["w"].tags == ("arms",)
    np.testing.assert_allclose(lib["w"].joint_pos, synthetic_clip.joint_pos, atol=1e-6)


def test_import_with_a_bad_file_writes_nothing(tmp_path, synthetic_clip):
    good = write_csv(tmp_path / "good.csv", synthetic_clip)
    bad = write_csv(tmp_path / "bad.csv", synthetic_clip, columns=30)
    with pytest.raises(MotionError, match="23-DoF"):
        run_import(ImportConfig(src=(good, bad), out=tmp_path / "out", fps=50.0))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "good.csv"]


def test_import_refuses_name_for_several_sources(tmp_path, synthetic_clip):
    a = write_csv(tmp_path / "a.csv", synthetic_clip)
    with pytest.raises(MotionError, match="--name needs exactly one source"):
        run_import(ImportConfig(src=(a, a), out=tmp_path / "out", fps=50.0, name="x"))


def test_import_real_csv(tmp_path, shared_motions):
    src = shared_motions / "lafan1_g1" / "walk1_subject1.csv"
    run_import(ImportConfig(src=(src,), out=tmp_path / "lib", fps=30.0, start=0, stop=90))
    lib = load_library(tmp_path / "lib")
    assert lib.skill_names == ("walk1_subject1",) and lib.clips[0].num_frames == 149


def test_defaults_parse():
    cfg = switch.parse(["motions", "list", "builtin"])
    assert cfg == ListConfig(lib="builtin", json=False)
    cfg = switch.parse(["motions", "import", "a.csv", "b.npz", "--out", "lib", "--fps", "30"])
    assert isinstance(cfg, ImportConfig) and len(cfg.src) == 2 and cfg.fps == 30.0


def test_main_runs_list(tiny_lib, capsys):
    switch.main(["motions", "list", str(tiny_lib), "--json"])
    assert json.loads(capsys.readouterr().out)["skills"][0]["name"] == "synthetic"


@pytest.mark.parametrize(
    "args, expect",
    [([], ["motions"]), (["motions"], ["list", "import"]), (["motions", "import"], ["--fps"])],
)
def test_help_explains(capsys, args, expect):
    with pytest.raises(SystemExit) as e:
        switch.main([*args, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert all(word in out for word in expect)


def test_motion_error_exits_with_message(tmp_path):
    with pytest.raises(SystemExit, match="switch: error: .*manifest not found"):
        switch.main(["motions", "list", str(tmp_path)])
