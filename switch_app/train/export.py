"""Rebuild the actor from a checkpoint and export it to ONNX with its metadata (layer: train).

The ONNX graph is ``obs (B, obs_dim) float32 -> actions (B, 29)``: normaliser, MLP and the mean
of the Gaussian (deterministic). ``metadata.json`` beside it carries the observation layout,
joint order, action scale, default pose, dt and the robot/library hashes (BeyondMimic attaches
the same to its exported policies), so a runtime can check a policy against its env.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import GaussianDistribution
from tensordict import TensorDict

from switch_app.atomic import atomic_write
from switch_app.policy.policy import write_onnx_metadata
from switch_app.train.checkpoint import load_checkpoint


def actor_from_checkpoint(ckpt: dict) -> MLPModel:
    """Return the rsl_rl actor of a checkpoint dict, weights and normaliser loaded, eval mode."""
    ppo, meta = ckpt["config"]["ppo"], ckpt["metadata"]
    obs = TensorDict({"actor": torch.zeros(1, meta["obs_dim"])}, batch_size=[1])
    actor = MLPModel(
        obs,
        {"actor": ["actor"]},
        "actor",
        meta["action"]["dim"],
        hidden_dims=list(ppo["actor_hidden_dims"]),
        activation=ppo["activation"],
        obs_normalization=ppo["obs_normalization"],
        distribution_cfg={"class_name": GaussianDistribution, "init_std": ppo["init_std"]},
    )
    actor.load_state_dict(ckpt["actor"])
    return actor.eval()


def export_onnx(checkpoint: Path, out: Path) -> Path:
    """Write ``out`` (ONNX, opset 18) and ``out``'s ``metadata.json`` from a checkpoint file."""
    ckpt = load_checkpoint(checkpoint)
    model = actor_from_checkpoint(ckpt).as_onnx(verbose=False).eval()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    with contextlib.redirect_stdout(io.StringIO()):
        torch.onnx.export(
            model,
            model.get_dummy_inputs(),
            str(tmp),
            input_names=model.input_names,
            output_names=model.output_names,
            dynamic_shapes={"x": {0: torch.export.Dim("batch")}},
            opset_version=18,
            dynamo=True,
            external_data=False,  # one self-contained file (the tmp name must not leak)
        )
    meta = {**ckpt["metadata"], "iteration": ckpt["iteration"], "env_steps": ckpt["env_steps"]}
    # In the model too, as Policy.export_onnx writes it: without it the runtime took the file
    # for stale and exported anew, over a committed policy.onnx.
    write_onnx_metadata(tmp, meta)
    tmp.replace(out)
    with atomic_write(out.parent / "metadata.json", "w") as fh:
        fh.write(json.dumps(meta, indent=2) + "\n")
    return out
