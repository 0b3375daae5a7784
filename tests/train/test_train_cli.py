"""``switch train``: the tyro defaults parse, presets resolve, a tiny run and its resume."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
from tiny_run import tiny_cfg, tiny_library

from switch_app.cli.train import TrainCommandConfig, main, resolve_train_config, run_train
from switch_app.motion.manifest import save_library
from switch_app.train.config import PRESETS, AblationCfg, with_control_rate


def test_help_parses_defaults(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "--train.ppo.learning-rate" in out and "--preset" in out


def test_presets_set_only_the_ablation():
    base = resolve_train_config(TrainCommandConfig(out="x", preset="base", steps=10, num_envs=4))
    assert base.ablation == AblationCfg(False, False, False)
    assert (base.total_steps, base.env.num_envs) == (10, 4)
    assert replace(PRESETS["base_sg_b"](), ablation=AblationCfg()) == PRESETS["switch"]()
    custom = TrainCommandConfig(
        out="x",
        preset="base",
        train=replace(PRESETS["switch"](), ablation=AblationCfg(True, False, True)),
    )
    with pytest.raises(SystemExit, match="--preset base"):
        resolve_train_config(custom)


def test_control_rate_rescales_in_one_place():
    cfg = with_control_rate(PRESETS["switch"](), decimation=4)  # dt 0.04 = 2 x 0.02
    assert cfg.env.dt == pytest.approx(0.04)
    assert cfg.ppo.gamma == pytest.approx(0.99**2) and cfg.ppo.num_steps_per_env == 16
    assert cfg.env.reward.terms["action_rate"].weight == pytest.approx(-0.5 / 4)


def tiny_command(tmp_path, json: bool = False) -> TrainCommandConfig:
    """A one-iteration +SG run on the tiny library, everything under ``tmp_path``."""
    lib = tmp_path / "lib"
    save_library(lib, list(tiny_library().clips))
    return TrainCommandConfig(
        out=tmp_path / "run",
        motions=str(lib),
        preset="base_sg",
        json=json,
        onnx=False,
        graph_cache=tmp_path / "graphs",
        train=tiny_cfg(iterations=1),
    )


def test_tiny_run_json_and_resume(tmp_path, capsys):
    cmd = tiny_command(tmp_path, json=True)
    summary = run_train(cmd)
    assert json.loads(capsys.readouterr().out)["iterations"] == 1 == summary["iterations"]
    with pytest.raises(SystemExit, match="--resume"):
        run_train(cmd)
    again = run_train(replace(cmd, resume=True, steps=2 * 64))
    assert again["iterations"] == 2 and again["env_steps"] == 128


def test_resume_survives_a_deployment_cost_change_but_not_other_edges(tmp_path, monkeypatch):
    """graph_hash names the training edges: lambda_sw may change between runs, the hops not."""
    import switch_app.cli.train as train_cli
    from switch_app.graph import GraphCfg, load_or_build

    cmd = tiny_command(tmp_path)
    first = run_train(cmd)
    assert first["graph_hash"].startswith("edges-")

    def graph_with(cfg):
        monkeypatch.setattr(
            train_cli,
            "load_or_build",
            lambda library, cache_dir: load_or_build(library, cfg, cache_dir),
        )

    graph_with(GraphCfg(switch_penalty=37.0, hop_distance_weight=1.0))  # deployment only
    again = run_train(replace(cmd, resume=True, steps=2 * 64))
    assert again["graph_hash"] == first["graph_hash"] and again["iterations"] == 2
    graph_with(GraphCfg(source_stride=1))  # hops from every frame: other training edges
    with pytest.raises(SystemExit, match="graph_hash"):
        run_train(replace(cmd, resume=True, steps=3 * 64))


def test_an_anchor_share_outside_0_1_is_a_parse_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--out", "x", "--train.anchor-decay", "2"])
    assert e.value.code != 0 and "anchor_decay must lie in" in capsys.readouterr().err


def test_path_ratio_plans_on_the_graph_and_refuses_an_edges_file(tmp_path):
    import numpy as np
    from tiny_run import TINY_EDGES

    cmd = tiny_command(tmp_path)
    sampling = replace(cmd.train.sampling, path_ratio=0.5)
    cmd = replace(cmd, train=replace(cmd.train, sampling=sampling))
    assert run_train(cmd)["iterations"] == 1
    np.save(tmp_path / "edges.npy", TINY_EDGES)
    with pytest.raises(SystemExit, match="edges.npy .--edges. has no graph"):
        run_train(replace(cmd, out=tmp_path / "run2", edges=tmp_path / "edges.npy"))
