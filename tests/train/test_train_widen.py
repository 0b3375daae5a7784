"""Widening a training state: same actions and values, a resumable run, clear refusals."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch
from tiny_run import TINY_EDGES, tiny_cfg, tiny_library

from switch_app.cli.widen import WidenConfig, run_widen
from switch_app.sim.observations import ObsCfg
from switch_app.train.checkpoint import POLICY, load_checkpoint, save_checkpoint
from switch_app.train.runner import POLICY_FILE, TRAIN_STATE, Runner
from switch_app.train.widen import (
    WidenError,
    hidden_dims,
    widen_inputs,
    widen_policy,
    widen_state,
)

WIDE = (48, 40)


@pytest.fixture(scope="module")
def library():
    return tiny_library()


@pytest.fixture(scope="module")
def run(library, tmp_path_factory):
    """A 2-iteration tiny run (32 x 32 networks, with the observation normaliser)."""
    out = tmp_path_factory.mktemp("narrow")
    runner = Runner(tiny_cfg(iterations=2), library, TINY_EDGES, out)
    runner.learn()
    yield runner, out
    runner.close()


def _wide_cfg(iterations: int):
    cfg = tiny_cfg(iterations=iterations)
    return replace(cfg, ppo=replace(cfg.ppo, actor_hidden_dims=WIDE, critic_hidden_dims=WIDE))


def test_widened_networks_act_and_value_as_before(run, library, tmp_path):
    runner, out = run
    state = load_checkpoint(out / TRAIN_STATE)
    wide = widen_state(state, WIDE, WIDE)
    assert hidden_dims(wide["actor"]) == WIDE and hidden_dims(wide["critic"]) == WIDE
    assert hidden_dims(state["actor"]) == (32, 32)  # the source is left as it was
    path = tmp_path / TRAIN_STATE
    torch.save(wide, path)
    resumed = Runner(_wide_cfg(iterations=3), library, TINY_EDGES, tmp_path)
    resumed.load(path)
    obs = runner.env.get_observations()
    with torch.no_grad():
        a0 = runner.alg.get_policy()(obs)
        a1 = resumed.alg.get_policy()(obs)
        v0, v1 = runner.alg.critic(obs), resumed.alg.critic(obs)
    assert torch.allclose(a0, a1, atol=1e-5) and torch.allclose(v0, v1, atol=1e-5)
    assert (resumed.iteration, resumed.env_steps) == (runner.iteration, runner.env_steps)
    before = {k: v.clone() for k, v in resumed.alg.get_policy().state_dict().items()}
    resumed.learn()  # one more iteration trains the new units as well
    after = resumed.alg.get_policy().state_dict()
    assert resumed.iteration == 3
    assert not torch.equal(before["mlp.2.weight"][:, 32:], after["mlp.2.weight"][:, 32:])
    resumed.close()


def test_new_entries_start_with_zero_moments_and_the_old_ones_keep_theirs(run):
    state = load_checkpoint(run[1] / TRAIN_STATE)
    wide = widen_state(state, WIDE, WIDE)
    old, new = state["optimizer"]["state"], wide["optimizer"]["state"]
    assert old.keys() == new.keys()
    for i in old:
        m0, m1 = old[i]["exp_avg_sq"], new[i]["exp_avg_sq"]
        corner = tuple(slice(0, n) for n in m0.shape)
        assert torch.equal(m1[corner], m0)
        assert m1.sum() == pytest.approx(m0.sum())  # the rest is 0
    assert wide["config"]["ppo"]["actor_hidden_dims"] == list(WIDE)


@pytest.mark.parametrize(
    ("actor", "message"), [((16, 32), "narrower"), ((48, 40, 8), "hidden layers")]
)
def test_a_narrower_or_deeper_network_is_refused(run, actor, message):
    state = load_checkpoint(run[1] / TRAIN_STATE)
    with pytest.raises(WidenError, match=f"actor: .*{message}"):
        widen_state(state, actor, WIDE)


def test_cli_writes_a_new_file_and_refuses_to_overwrite_its_source(run, tmp_path, capsys):
    src = run[1] / TRAIN_STATE
    out = tmp_path / "wide.pt"
    summary = run_widen(WidenConfig(state=src, out=out, actor_hidden_dims=WIDE, json=True))
    assert summary["actor_hidden_dims"] == [[32, 32], list(WIDE)]
    assert summary["critic_hidden_dims"] == [[32, 32], [512, 256]]
    assert hidden_dims(load_checkpoint(out)["critic"]) == (512, 256)
    assert '"actor_parameters"' in capsys.readouterr().out
    with pytest.raises(SystemExit, match="write a new file"):
        run_widen(WidenConfig(state=src, out=src))
    with pytest.raises(SystemExit, match="not found"):
        run_widen(WidenConfig(state=tmp_path / "none.pt", out=tmp_path / "x.pt"))


def test_cli_names_the_file_and_the_layer_it_cannot_widen(run, tmp_path):
    src = run[1] / TRAIN_STATE
    with pytest.raises(SystemExit, match=rf"{src}: actor: .*narrower"):
        run_widen(WidenConfig(state=src, out=tmp_path / "x.pt", actor_hidden_dims=(16, 16)))
    assert not (tmp_path / "x.pt").exists()


def test_a_shipped_checkpoint_widens_its_actor_for_a_warm_start(run, library, tmp_path):
    runner, out = run
    ckpt = load_checkpoint(out / POLICY_FILE, POLICY)
    wide = widen_policy(ckpt, WIDE)
    assert "critic" not in wide and hidden_dims(wide["actor"]) == WIDE
    assert wide["config"]["ppo"]["actor_hidden_dims"] == list(WIDE)
    path = save_checkpoint(tmp_path / "wide.pt", wide)
    warm = Runner(_wide_cfg(iterations=1), library, TINY_EDGES, tmp_path / "run")
    warm.init_from(path)  # the critic is the run's own, fresh
    obs = runner.env.get_observations()
    with torch.no_grad():
        a0, a1 = runner.alg.get_policy()(obs), warm.alg.get_policy()(obs)
    assert torch.allclose(a0, a1, atol=1e-5)
    warm.close()


def test_cli_widens_a_shipped_checkpoint_without_a_critic(run, tmp_path, capsys):
    out = tmp_path / "wide.pt"
    summary = run_widen(WidenConfig(state=run[1] / POLICY_FILE, out=out, actor_hidden_dims=WIDE))
    assert summary["kind"] == POLICY and "critic_hidden_dims" not in summary
    assert summary["actor_hidden_dims"] == [[32, 32], list(WIDE)]
    assert "--init-from" in capsys.readouterr().out
    assert load_checkpoint(out, POLICY)["kind"] == POLICY


def test_a_lookahead_widens_the_inputs_and_the_resumed_run_acts_as_before(run, library, tmp_path):
    runner, out = run
    state = load_checkpoint(out / TRAIN_STATE)
    state["anchor"] = {k: v.clone() for k, v in state["actor"].items() if "normalizer" not in k}
    wide = widen_inputs(state, (3, 6))
    layout = wide["metadata"]["obs_layout"]
    assert layout["cfg"]["lookahead"] == [3, 6] and wide["config"]["env"]["obs"]["lookahead"]
    assert wide["metadata"]["obs_dim"] == state["metadata"]["obs_dim"] + 68
    at = sum(n for _, n in state["metadata"]["obs_layout"]["guidance"])
    new = slice(at, at + 68)
    w0, w1 = state["actor"]["mlp.0.weight"], wide["actor"]["mlp.0.weight"]
    assert torch.equal(w1[:, :at], w0[:, :at]) and torch.equal(w1[:, at + 68 :], w0[:, at:])
    assert not w1[:, new].any() and wide["anchor"]["mlp.0.weight"][:, new].isnan().all()
    std = wide["actor"]["obs_normalizer._std"].reshape(-1)
    assert std.shape[0] == wide["metadata"]["obs_dim"] and (std[new] == 1).all()
    path = tmp_path / TRAIN_STATE
    torch.save(wide, path)
    cfg = replace(tiny_cfg(iterations=3, obs=ObsCfg(lookahead=(3, 6))), anchor_decay=0.5)
    resumed = Runner(cfg, library, TINY_EDGES, tmp_path)
    resumed.load(path)  # the layout in the state is the env's: accepted
    obs = resumed.env.get_observations()
    keep = [i for i in range(obs["actor"].shape[1]) if not at <= i < at + 68]
    narrow = obs.clone()
    narrow["actor"] = obs["actor"][:, keep]
    narrow["critic"] = obs["critic"][
        :, keep + list(range(obs["actor"].shape[1], obs["critic"].shape[1]))
    ]
    with torch.no_grad():
        a0, a1 = runner.alg.get_policy()(narrow), resumed.alg.get_policy()(obs)
        v0, v1 = runner.alg.critic(narrow), resumed.alg.critic(obs)
    assert torch.allclose(a0, a1, atol=1e-5) and torch.allclose(v0, v1, atol=1e-5)
    assert not torch.allclose(obs["actor"][:, new], torch.zeros(())), "the lookahead is observed"
    resumed.learn()  # one anchored iteration: the new columns learn and are not pulled back
    w = resumed.alg.get_policy().state_dict()["mlp.0.weight"]
    assert w[:, new].abs().sum() > 0 and not w.isnan().any()
    resumed.close()


def test_a_lookahead_must_extend_the_one_the_state_has(run):
    state = load_checkpoint(run[1] / TRAIN_STATE)
    wide = widen_inputs(state, (3,))
    with pytest.raises(WidenError, match="must extend"):
        widen_inputs(wide, (3,))
    with pytest.raises(WidenError, match="must extend"):
        widen_inputs(wide, (4, 3))
    assert widen_inputs(wide, (3, 9))["metadata"]["obs_dim"] == wide["metadata"]["obs_dim"] + 34
