"""Training smoke run, VecEnv contract, checkpoint round trip, refusals and seeding (STYLE 28)."""

from __future__ import annotations

import csv
import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from conftest import make_synthetic_clip
from tiny_run import NUM_ENVS, NUM_STEPS, TINY_EDGES, tiny_cfg, tiny_library

from switch_app.motion.library import MotionLibrary
from switch_app.sim.observations import ObsCfg
from switch_app.train.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from switch_app.train.runner import LOG_FILE, POLICY_FILE, TRAIN_STATE, Runner


@pytest.fixture(scope="module")
def library():
    return tiny_library()


def params(runner):
    return {k: v.clone() for k, v in runner.alg.get_policy().state_dict().items()}


@pytest.fixture(scope="module")
def trained(library, tmp_path_factory):
    """A 2-iteration run; returns (runner, parameters before training, out dir)."""
    out = tmp_path_factory.mktemp("run")
    runner = Runner(tiny_cfg(iterations=2), library, TINY_EDGES, out)
    before = params(runner)
    runner.learn()
    yield runner, before, out
    runner.close()


def test_critic_warmup_moves_only_the_critic(library, tmp_path):
    cfg = replace(tiny_cfg(iterations=2), critic_warmup_steps=NUM_ENVS * NUM_STEPS)
    runner = Runner(cfg, library, TINY_EDGES, tmp_path)
    actor, critic = params(runner), _critic(runner)
    lr = runner.alg.learning_rate
    runner.learn(stop_at=NUM_ENVS * NUM_STEPS)  # the warm-up iteration
    weights = [k for k in actor if not k.startswith("obs_normalizer")]  # it counts samples
    assert all(torch.equal(actor[k], params(runner)[k]) for k in weights)
    assert any(not torch.equal(critic[k], v) for k, v in _critic(runner).items())
    assert runner.alg.learning_rate == lr and runner.alg.schedule == "adaptive"
    runner.learn()  # past the warm-up the actor trains
    assert any(not torch.equal(actor[k], params(runner)[k]) for k in weights)
    runner.close()


def _critic(runner):
    return {k: v.clone() for k, v in runner.alg.critic.state_dict().items()}


def test_vecenv_contract(trained):
    env = trained[0].env
    obs = env.get_observations()
    assert set(obs.keys()) == {"actor", "critic"} and obs["actor"].dtype == torch.float32
    obs, rew, done, extras = env.step(torch.zeros(NUM_ENVS, 29))
    assert rew.shape == (NUM_ENVS,) and done.shape == (NUM_ENVS,)
    assert extras["time_outs"].dtype == torch.bool
    log = extras["log"]
    assert {"/reward/body_pos", "/error/mpbpe", "/termination/body_pos"} <= set(log)
    assert log["/curriculum/termination_threshold"] == pytest.approx(env.env.termination_threshold)


def test_two_iterations_change_parameters_and_log(trained):
    runner, before, out = trained
    after = params(runner)
    assert runner.iteration == 2 and runner.env_steps == 2 * NUM_ENVS * 8
    assert any(not torch.equal(before[k], after[k]) for k in before)
    rows = list(csv.DictReader(open(out / LOG_FILE)))
    assert len(rows) == 2
    for key in (
        "rew/action_rate",
        "error/mpbpe",
        "term/body_pos",
        "curriculum/aug_prob",
        "approx_kl",
        "clip_fraction",
        "explained_variance",
        "loss/value",
        "steps_per_s",
        "falls_per_min/a",
        "falls_per_min/b",
    ):
        assert key in rows[0]
    rates = [float(r[f"falls_per_min/{k}"]) for r in rows for k in "ab" if r[f"falls_per_min/{k}"]]
    assert rates and all(v >= 0.0 for v in rates)
    assert (out / "training_curve.png").stat().st_size > 0


def test_save_load_restores_weights_iteration_normaliser(trained, library, tmp_path):
    runner, _, out = trained
    fresh = Runner(tiny_cfg(iterations=2), library, TINY_EDGES, tmp_path)
    fresh.load(out / TRAIN_STATE)
    for k, v in runner.alg.get_policy().state_dict().items():
        assert torch.equal(v, fresh.alg.get_policy().state_dict()[k]), k
    a, b = runner.alg.get_policy().obs_normalizer, fresh.alg.get_policy().obs_normalizer
    assert torch.equal(a._mean, b._mean) and torch.equal(a._std, b._std) and a.count == b.count > 0
    assert (fresh.iteration, fresh.env_steps) == (runner.iteration, runner.env_steps)
    s0, s1 = runner.alg.optimizer.state_dict()["state"], fresh.alg.optimizer.state_dict()["state"]
    assert s0.keys() == s1.keys() and all(
        torch.equal(s0[k]["exp_avg"], s1[k]["exp_avg"]) for k in s0
    )
    fresh.close()


def test_policy_checkpoint_is_small_and_has_no_optimiser(trained):
    ckpt = load_checkpoint(trained[2] / POLICY_FILE, kind="policy")
    assert "optimizer" not in ckpt and "critic" not in ckpt
    meta = ckpt["metadata"]
    assert meta["obs_dim"] == ckpt["obs_normalizer"]["mean"].shape[0]
    assert len(meta["action"]["joint_names"]) == 29 and len(meta["robot_hash"]) == 64


def test_init_from_a_shipped_checkpoint_starts_at_its_learning_rate(library, trained, tmp_path):
    """The shipped file keeps the run's adaptive rate in its metadata; a fine-tune of it
    starts there, not at the configured 1e-3 (a KL of 34-40 in its first actor update)."""
    _, _, src = trained
    state = load_checkpoint(src / TRAIN_STATE)
    shipped = load_checkpoint(src / POLICY_FILE, kind="policy")
    assert shipped["metadata"]["learning_rate"] == pytest.approx(state["learning_rate"])
    shipped["metadata"]["learning_rate"] = 3.3e-4  # as an adapted run would have it
    save_checkpoint(tmp_path / "shipped.pt", shipped)
    runner = Runner(tiny_cfg(iterations=1), library, TINY_EDGES, tmp_path / "run")
    assert runner.alg.learning_rate == pytest.approx(1e-3)
    runner.init_from(tmp_path / "shipped.pt")
    assert runner.alg.learning_rate == pytest.approx(3.3e-4)
    assert runner.alg.optimizer.param_groups[0]["lr"] == pytest.approx(3.3e-4)
    runner.close()


def test_mismatched_layout_is_refused(trained, library, tmp_path):
    cfg = tiny_cfg(obs=ObsCfg(history=2))
    other = Runner(cfg, library, TINY_EDGES, tmp_path)
    path = trained[2] / TRAIN_STATE
    with pytest.raises(CheckpointError, match=r"train_state\.pt.*obs_layout\.cfg\.history"):
        other.load(path)
    other.close()


def test_truncated_checkpoint_raises_clear_error(trained, tmp_path):
    data = (trained[2] / TRAIN_STATE).read_bytes()
    bad = tmp_path / "cut.pt"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=r"cut\.pt: cannot read checkpoint \(truncated"):
        load_checkpoint(bad)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.pt"):
        load_checkpoint(junk)


def test_same_seed_gives_same_first_iteration(library, tmp_path):
    rows, weights = [], []
    for k in range(2):
        r = Runner(tiny_cfg(iterations=1), library, TINY_EDGES, tmp_path / str(k))
        r.learn()
        rows.append(r.history[0])
        weights.append(params(r))
        r.close()
    for key in ("loss/value", "loss/surrogate", "approx_kl", "rew/body_pos", "error/mpbpe"):
        assert rows[0][key] == rows[1][key], key
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])


def test_onnx_export_matches_the_actor(trained, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    import numpy as np
    from tensordict import TensorDict

    from switch_app.train.export import actor_from_checkpoint, export_onnx

    path = export_onnx(trained[2] / POLICY_FILE, tmp_path / "policy.onnx")
    x = np.random.default_rng(0).normal(size=(3, trained[0].metadata["obs_dim"])).astype(np.float32)
    y = ort.InferenceSession(str(path)).run(None, {"obs": x})[0]
    actor = actor_from_checkpoint(load_checkpoint(trained[2] / POLICY_FILE))
    with torch.inference_mode():
        z = actor(TensorDict({"actor": torch.from_numpy(x)}, batch_size=[3])).numpy()
    np.testing.assert_allclose(y, z, atol=1e-4)
    assert (tmp_path / "metadata.json").exists()
    # The runtime takes the file as fresh for this checkpoint: same metadata in the model.
    from switch_app.eval.runtime import _fresh_onnx
    from switch_app.policy.policy import Policy, onnx_metadata

    policy = Policy.load(trained[2] / POLICY_FILE)
    assert onnx_metadata(path)["env_steps"] == policy.metadata["env_steps"]
    before = path.stat().st_mtime_ns
    assert _fresh_onnx(policy, path) == path and path.stat().st_mtime_ns == before


def test_append_row_widens_the_header_for_new_columns(tmp_path):
    """A resumed run that logs more columns keeps them (csv's writer would drop them)."""
    from switch_app.train.logs import append_row, read_log

    log = tmp_path / "log.csv"
    append_row(log, {"iteration": 1, "a": 0.5}, new=True)
    append_row(log, {"iteration": 2, "a": 0.25, "b": 3.0}, new=False)
    append_row(log, {"iteration": 3, "a": 0.0}, new=False)
    rows = read_log(log)
    assert [r["iteration"] for r in rows] == [1.0, 2.0, 3.0]
    assert rows[1]["b"] == 3.0 and math.isnan(rows[0]["b"]) and math.isnan(rows[2]["b"])


def test_smooth_is_a_trailing_mean_that_skips_nans():
    from switch_app.train.logs import smooth

    out = smooth([1.0, math.nan, 3.0, 5.0], window=2)
    np.testing.assert_allclose(out, [1.0, 1.0, 3.0, 4.0])


def test_truncate_log_drops_rows_past_the_checkpoint(tmp_path):
    """Pins the resume bug: rows after the checkpoint were kept and then written again."""
    from switch_app.train.logs import truncate_log

    log = tmp_path / "train_log.csv"
    log.write_text("iteration,env_steps\n1,10\n2,20\n3,30\n4,40\n")
    rows = truncate_log(log, 2)
    assert [r["iteration"] for r in rows] == [1.0, 2.0]
    assert log.read_text() == "iteration,env_steps\n1,10\n2,20\n"


def test_interrupt_saves_both_checkpoints(tmp_path):
    """Ctrl-C (or SIGTERM via the CLI) mid-run still leaves train_state.pt and checkpoint.pt."""
    runner = Runner(tiny_cfg(iterations=5), tiny_library(), TINY_EDGES, tmp_path)
    real, calls = runner._collect, []

    def collect(obs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(obs)

    runner._collect = collect
    result = runner.learn()
    runner.close()
    assert result["iteration"] == 1
    assert (tmp_path / "train_state.pt").exists() and (tmp_path / "checkpoint.pt").exists()


def test_symmetry_augmentation_trains_on_mirrored_batches(library, tmp_path):
    """With symmetry on, rsl_rl's update sees [batch; mirror] and logs the mirror loss."""
    from dataclasses import replace

    from switch_app.train.vecenv import mirror_augment

    cfg = tiny_cfg(iterations=2)
    cfg = replace(cfg, ppo=replace(cfg.ppo, symmetry_augmentation=True, mirror_loss_coef=0.1))
    runner = Runner(cfg, library, TINY_EDGES, tmp_path)
    obs = runner.env.get_observations()
    act = torch.randn(NUM_ENVS, 29)
    aug_obs, aug_act = mirror_augment(runner.env, obs, act)
    assert aug_obs.batch_size[0] == 2 * NUM_ENVS and aug_act.shape == (2 * NUM_ENVS, 29)
    torch.testing.assert_close(aug_obs[:NUM_ENVS]["actor"], obs["actor"])
    twice, twice_act = mirror_augment(runner.env, aug_obs[NUM_ENVS:], aug_act[NUM_ENVS:])
    torch.testing.assert_close(twice[NUM_ENVS:]["critic"], obs["critic"])
    torch.testing.assert_close(twice_act[NUM_ENVS:], act)
    before = params(runner)
    runner.learn()
    assert any(not torch.equal(before[k], v) for k, v in params(runner).items())
    rows = list(csv.DictReader(open(tmp_path / LOG_FILE)))
    assert float(rows[-1]["loss/symmetry"]) >= 0.0
    runner.close()


def test_stop_at_pauses_and_resume_finishes_the_same_schedule(library, tmp_path):
    """learn(stop_at) ends early with the curricula of the full budget; --resume finishes it."""
    batch = NUM_ENVS * 8
    first = Runner(tiny_cfg(iterations=3), library, TINY_EDGES, tmp_path)
    first.learn(stop_at=batch)
    assert (first.iteration, first.env_steps) == (1, batch)
    assert first.progress == pytest.approx(1 / 3)
    first.close()
    second = Runner(tiny_cfg(iterations=3), library, TINY_EDGES, tmp_path)
    second.load(tmp_path / TRAIN_STATE)
    second.learn()
    assert (second.iteration, second.env_steps) == (3, 3 * batch)
    assert len(list(csv.DictReader(open(tmp_path / LOG_FILE)))) == 3
    second.close()


def test_init_from_warm_starts_on_edited_motions(library, trained, tmp_path):
    """--init-from takes the weights onto an edited library; --resume refuses that library."""
    _, _, src = trained
    clips = (make_synthetic_clip("a", 60), make_synthetic_clip("b", 60, 0.5))
    edited = MotionLibrary("tiny", clips)
    assert edited.content_hash() != library.content_hash()
    runner = Runner(tiny_cfg(iterations=1), edited, TINY_EDGES, tmp_path)
    with pytest.raises(CheckpointError, match="library_hash"):
        runner.load(src / TRAIN_STATE)
    source = load_checkpoint(src / TRAIN_STATE)
    runner.init_from(src / TRAIN_STATE)
    for k, v in source["actor"].items():
        torch.testing.assert_close(runner.alg.get_policy().state_dict()[k], v)
    for k, v in source["critic"].items():
        torch.testing.assert_close(runner.alg.critic.state_dict()[k], v)
    assert (runner.iteration, runner.env_steps) == (0, 0)
    assert runner.alg.learning_rate == pytest.approx(source["learning_rate"])
    assert runner.alg.optimizer.param_groups[0]["lr"] == pytest.approx(source["learning_rate"])
    meta = runner.metadata["init_from"]
    assert meta["library_hash"] == library.content_hash() and meta["env_steps"] == 2 * NUM_ENVS * 8
    runner.learn()
    saved = load_checkpoint(tmp_path / TRAIN_STATE)
    assert saved["metadata"]["init_from"]["path"] == str(src / TRAIN_STATE)
    assert saved["metadata"]["library_hash"] == edited.content_hash()
    runner.close()


def test_init_from_refuses_another_observation_layout(trained, library, tmp_path):
    _, _, src = trained
    runner = Runner(tiny_cfg(iterations=1, obs=ObsCfg(history=2)), library, TINY_EDGES, tmp_path)
    with pytest.raises(CheckpointError, match="does not match"):
        runner.init_from(src / POLICY_FILE)
    runner.close()


def _distance(runner, source):
    """L2 distance of the runner's actor weights from a checkpoint's."""
    now = runner.alg.get_policy().state_dict()
    weights = [k for k in source["actor"] if not k.startswith("obs_normalizer")]  # a count
    return float(sum(((now[k] - source["actor"][k]) ** 2).sum() for k in weights) ** 0.5)


def test_anchor_pulls_the_actor_back_toward_its_warm_start(library, trained, tmp_path):
    """Same seed and start: with the anchor the actor ends nearer its warm start, the distance
    is logged, and a resumed run takes the anchor (not its own start) along."""
    _, _, src = trained
    source = load_checkpoint(src / TRAIN_STATE)
    dist = {}
    for decay in (0.0, 0.5):
        cfg = replace(tiny_cfg(iterations=2), anchor_decay=decay)
        runner = Runner(cfg, library, TINY_EDGES, tmp_path / str(decay))
        runner.init_from(src / TRAIN_STATE)
        runner.learn()
        dist[decay] = _distance(runner, source)
        runner.close()
    assert 0 < dist[0.5] < 0.7 * dist[0.0], dist
    with open(tmp_path / "0.5" / LOG_FILE) as f:
        logged = [float(r["loss/anchor_distance"]) for r in csv.DictReader(f)]
    assert len(logged) == 2 and logged[-1] == pytest.approx(dist[0.5], rel=1e-4)
    assert "anchor" in load_checkpoint(tmp_path / "0.5" / TRAIN_STATE)
    assert "anchor" not in load_checkpoint(tmp_path / "0.5" / POLICY_FILE)  # shipped: small
    cfg = replace(tiny_cfg(iterations=3), anchor_decay=0.5)
    resumed = Runner(cfg, library, TINY_EDGES, tmp_path)
    resumed.load(tmp_path / "0.5" / TRAIN_STATE)
    names = {k for k, _ in resumed.alg.get_policy().named_parameters()}
    assert set(resumed.anchor) == names
    for k in names:
        torch.testing.assert_close(resumed.anchor[k], source["actor"][k])
    resumed.close()


def test_anchor_needs_a_warm_start_and_a_share(library, tmp_path):
    cfg = replace(tiny_cfg(iterations=1), anchor_decay=0.1)
    runner = Runner(cfg, library, TINY_EDGES, tmp_path)
    with pytest.raises(ValueError, match="init-from"):
        runner.learn()
    runner.close()
    with pytest.raises(ValueError, match=r"anchor_decay must lie in \[0, 1\], got 1.5"):
        replace(cfg, anchor_decay=1.5)  # refused with the config, before any env is built


def test_a_run_from_before_edge_hashes_is_refused_with_the_way_on():
    """A graph_hash that is a graph cache key (no ``edges-``) says to use --init-from."""
    from pathlib import Path

    from switch_app.train.checkpoint import check_compatible

    old = {"metadata": {"graph_hash": "3f2a9c"}}
    with pytest.raises(CheckpointError, match=r"run\.pt.*graph_hash.*--init-from"):
        check_compatible(old, Path("run.pt"), {"graph_hash": "edges-1b"}, ("graph_hash",))
    new = {"metadata": {"graph_hash": "edges-aa"}}
    with pytest.raises(CheckpointError) as e:
        check_compatible(new, Path("run.pt"), {"graph_hash": "edges-1b"}, ("graph_hash",))
    assert "--init-from" not in str(e.value)


def test_a_warm_std_replaces_the_sources_action_std_and_is_what_the_anchor_holds(
    library, trained, tmp_path
):
    """--train.warm-std: the mean network is the source's, every std is the given one, and
    the anchor keeps that std (not the source's) to pull back to."""
    _, _, src = trained
    source = load_checkpoint(src / TRAIN_STATE)
    cfg = replace(tiny_cfg(iterations=1), anchor_decay=0.1, warm_std=0.4)
    runner = Runner(cfg, library, TINY_EDGES, tmp_path)
    runner.init_from(src / TRAIN_STATE)
    actor = runner.alg.get_policy()
    std = actor.distribution.std_param
    torch.testing.assert_close(std, torch.full_like(std, 0.4))
    source_std = source["actor"]["distribution.std_param"]
    assert not torch.allclose(source_std, torch.full_like(source_std, 0.4))
    weights = [k for k in source["actor"] if k.startswith("mlp.")]
    assert weights
    for k in weights:
        torch.testing.assert_close(actor.state_dict()[k], source["actor"][k])
    torch.testing.assert_close(runner.anchor["distribution.std_param"], std)
    runner.close()
    with pytest.raises(ValueError, match="warm_std must be > 0"):
        replace(tiny_cfg(iterations=1), warm_std=0.0)


def test_a_warm_start_keeps_the_scheduler_settings_its_source_carries(trained, library, tmp_path):
    """A fine-tune of a policy with recorded settings (the shipped one: recovery_B in
    roll_over) writes checkpoints that run with them, not with SchedulerCfg's defaults."""
    import shutil

    from switch_app.policy.policy import Policy, set_scheduler_settings

    _, _, src = trained
    source = tmp_path / "source.pt"
    shutil.copy(src / POLICY_FILE, source)
    set_scheduler_settings(source, {"recovery_B": 24.0, "stall_replans": 5})
    out = tmp_path / "run"
    runner = Runner(tiny_cfg(iterations=1), library, TINY_EDGES, out)
    runner.init_from(source)
    runner.learn()
    runner.close()
    saved = Policy.load(out / POLICY_FILE).metadata["scheduler"]
    assert saved == {"recovery_B": 24.0, "stall_replans": 5}
    resumed = Runner(tiny_cfg(iterations=2), library, TINY_EDGES, out)
    resumed.load(out / TRAIN_STATE)  # a resumed run keeps what its warm start recorded
    resumed.learn()
    resumed.close()
    meta = Policy.load(out / POLICY_FILE).metadata
    assert meta["scheduler"] == saved and meta["init_from"]["path"] == str(source)
    plain = Runner(tiny_cfg(iterations=1), library, TINY_EDGES, tmp_path / "plain")
    plain.init_from(src / POLICY_FILE)  # a source without settings gives a run without them
    assert "scheduler" not in plain.metadata
    plain.close()
