"""Policy inference from a checkpoint dict; ONNX export gives the same actions."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from switch_app.policy.policy import Policy, PolicyError, onnx_metadata


def _fake_checkpoint(path, obs_dim=12):
    torch.manual_seed(0)
    state = {
        "obs_normalizer._mean": torch.randn(1, obs_dim),
        "obs_normalizer._std": torch.rand(1, obs_dim) + 0.5,
        "mlp.0.weight": torch.randn(16, obs_dim),
        "mlp.0.bias": torch.randn(16),
        "mlp.2.weight": torch.randn(29, 16),
        "mlp.2.bias": torch.randn(29),
        "distribution.std_param": torch.ones(29),
    }
    meta = {"joint_names": [f"j{i}" for i in range(29)], "action": {"scale": [0.1] * 29}}
    torch.save({"actor": state, "metadata": meta, "iteration": 3}, path)
    return state


def test_forward_matches_hand_computation(tmp_path):
    state = _fake_checkpoint(tmp_path / "p.pt")
    pol = Policy.load(tmp_path / "p.pt")
    x = np.random.default_rng(0).normal(size=(5, 12)).astype(np.float32)
    xt = torch.from_numpy(x)
    h = (xt - state["obs_normalizer._mean"]) / (state["obs_normalizer._std"] + 1e-2)
    h = torch.nn.functional.elu(h @ state["mlp.0.weight"].T + state["mlp.0.bias"])
    want = (h @ state["mlp.2.weight"].T + state["mlp.2.bias"]).numpy()
    np.testing.assert_allclose(pol.act(x), want, rtol=1e-5, atol=1e-5)
    assert pol.metadata["iteration"] == 3 and pol.config is None


def test_the_training_config_comes_with_the_policy(tmp_path):
    _fake_checkpoint(tmp_path / "p.pt")
    ckpt = torch.load(tmp_path / "p.pt", weights_only=True)
    torch.save({**ckpt, "config": {"env": {"dt": 0.02}}}, tmp_path / "c.pt")
    assert Policy.load(tmp_path / "c.pt").config == {"env": {"dt": 0.02}}


def test_onnx_export_gives_same_actions_and_metadata(tmp_path):
    _fake_checkpoint(tmp_path / "p.pt")
    pol = Policy.load(tmp_path / "p.pt")
    x = np.random.default_rng(1).normal(size=(7, 12)).astype(np.float32)
    torch_actions = pol.act(x)
    onnx_path = pol.export_onnx(tmp_path / "p.onnx")
    assert onnx_metadata(onnx_path)["joint_names"][3] == "j3"
    pol.use_onnx(onnx_path)
    np.testing.assert_allclose(pol.act(x), torch_actions, rtol=1e-4, atol=1e-5)


def test_bad_files_are_refused(tmp_path):
    with pytest.raises(PolicyError, match="not found"):
        Policy.load(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(PolicyError, match="cannot read"):
        Policy.load(tmp_path / "junk.pt")
    torch.save({"weights": torch.zeros(1)}, tmp_path / "foreign.pt")
    with pytest.raises(PolicyError, match="not a Switch policy"):
        Policy.load(tmp_path / "foreign.pt")


@pytest.mark.parametrize(
    ("library_name", "want"),
    [(None, "builtin"), ("builtin", "builtin"), ("builtin-roll", "builtin-roll"), ("lafan", None)],
)
def test_trained_motions_names_the_built_in_library(tmp_path, library_name, want):
    """The library a policy runs on by default: the built-in one it was trained on."""
    _fake_checkpoint(tmp_path / "p.pt")
    ckpt = torch.load(tmp_path / "p.pt", weights_only=True)
    if library_name is not None:
        ckpt["metadata"]["library_name"] = library_name
    torch.save(ckpt, tmp_path / "p.pt")
    pol = Policy.load(tmp_path / "p.pt")
    if want is None:
        with pytest.raises(PolicyError, match="'lafan', which is not built in.*--motions"):
            pol.trained_motions()
    else:
        assert pol.trained_motions() == want


def test_scheduler_settings_are_written_into_the_checkpoint_and_beside_it(tmp_path):
    import json

    from switch_app.policy.policy import SCHEDULER_KEY, set_scheduler_settings

    path = tmp_path / "checkpoint.pt"
    _fake_checkpoint(path)
    (tmp_path / "metadata.json").write_text(json.dumps({"library_name": "builtin-roll"}))
    set_scheduler_settings(path, {"recovery_B": 24.0, "recovery_B_skills": ("roll_over",)})
    want = {"recovery_B": 24.0, "recovery_B_skills": ["roll_over"]}
    assert Policy.load(path).metadata[SCHEDULER_KEY] == want
    side = json.loads((tmp_path / "metadata.json").read_text())
    assert side == {"library_name": "builtin-roll", SCHEDULER_KEY: want}
    before = path.read_bytes()
    with pytest.raises(PolicyError, match="scheduler setting 'A' = \\{"):
        set_scheduler_settings(path, {"A": {"nested": 1}})
    assert path.read_bytes() == before  # refused before anything was written
    set_scheduler_settings(path, {})
    assert Policy.load(path).metadata[SCHEDULER_KEY] == {}
