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


def test_tiny_run_json_and_resume(tmp_path, capsys):
    lib = tmp_path / "lib"
    save_library(lib, list(tiny_library().clips))
    cmd = TrainCommandConfig(
        out=tmp_path / "run",
        motions=str(lib),
        preset="base_sg",
        json=True,
        onnx=False,
        graph_cache=tmp_path / "graphs",
        train=tiny_cfg(iterations=1),
    )
    summary = run_train(cmd)
    assert json.loads(capsys.readouterr().out)["iterations"] == 1 == summary["iterations"]
    with pytest.raises(SystemExit, match="--resume"):
        run_train(cmd)
    again = run_train(replace(cmd, resume=True, steps=2 * 64))
    assert again["iterations"] == 2 and again["env_steps"] == 128
