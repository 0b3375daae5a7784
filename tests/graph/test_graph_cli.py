"""``switch graph build / plan / plot`` smoke tests on a synthetic library."""

from __future__ import annotations

import json

import pytest
from conftest import make_synthetic_clip

from switch_app.cli import graph as graph_cli
from switch_app.motion.library import MotionLibrary


@pytest.fixture
def cli(monkeypatch, tmp_path):
    """Run ``switch graph ARGS`` on a 3-skill synthetic library with a temp cache; return stdout."""
    lib = MotionLibrary(
        "synthetic",
        (
            make_synthetic_clip("stand", 20, 0.0),
            make_synthetic_clip("wave", 25, 1.5),
            make_synthetic_clip("bow", 15, 3.0),
        ),
    )
    monkeypatch.setattr(graph_cli, "load_motion_library", lambda spec: lib)

    def run(*args: str) -> str:
        graph_cli.main([*args, "--cache-dir", str(tmp_path)])
        return ""

    return run


def test_build_json(cli, capsys, tmp_path):
    cli("build", "--json")
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == 60 and out["consecutive_edges"] == 57 and not out["cache_hit"]
    assert out["nodes"] == 60 + out["buffer_nodes"]
    cli("build", "--json")
    again = json.loads(capsys.readouterr().out)
    assert again["cache_hit"] and again["cache_path"] == out["cache_path"]


def test_build_text(cli, capsys):
    cli("build", "--graph.source-stride", "2")
    out = capsys.readouterr().out
    assert "built in" in out and "60 frames" in out and "cache:" in out


@pytest.mark.parametrize("planner", ["graph", "nn"])
def test_plan(cli, capsys, planner):
    cli("plan", "--from", "wave:10", "--to", "bow", "--planner", planner, "--json")
    out = json.loads(capsys.readouterr().out)
    assert out["reached"] and out["segments"][-1]["skill"] == "bow"
    assert out["segments"][-1]["frames"][0] < 2  # tau = 0.1 of 15 frames: bow:0 or bow:1
    assert all(h["distance"] >= 0 for h in out["hops"]) and out["total_cost"] > 0
    assert all(h["height_gap"] >= 0 and h["vz_gap"] >= 0 for h in out["hops"])
    cli("plan", "--from", "wave:-1", "--to", "bow", "--planner", planner, "--no-entry-search")
    text = capsys.readouterr().out
    assert text.startswith("entry wave:24;") and "hop wave:" in text and "root gap" in text


def test_plan_bad_arguments(cli):
    with pytest.raises(SystemExit, match="SKILL:FRAME"):
        cli("plan", "--from", "wave", "--to", "bow")
    with pytest.raises(SystemExit, match="frames 0..24"):
        cli("plan", "--from", "wave:99", "--to", "bow")
    with pytest.raises(SystemExit, match="no skill 'jump'"):
        cli("plan", "--from", "wave:3", "--to", "jump")


def test_plot(cli, tmp_path):
    out = tmp_path / "g.png"
    cli("plot", "--from", "stand:5", "--to", "bow", "--out", str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_tyro_defaults_parse():
    import tyro

    for name, (cfg_type, _) in graph_cli.SUBCOMMANDS.items():
        required = {"plan": ["--from", "a:0", "--to", "b"], "plot": ["--out", "x.png"]}
        cfg = tyro.cli(cfg_type, args=required.get(name, []))
        assert isinstance(cfg, cfg_type)
