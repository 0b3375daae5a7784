"""Policy inference from a shipped checkpoint, in torch or ONNX Runtime (layer: policy).

The policy layer knows neither the env nor the learner: a checkpoint is a plain dict (see
``switch_app.train.checkpoint``) whose actor state dict is an rsl_rl ``MLPModel``
(``obs_normalizer._mean/_std``, ``mlp.{2i}.weight/bias`` with ELU between layers). The
observation layout and action metadata travel with it and are exposed as ``metadata``, as in
BeyondMimic's ONNX export (joint names, gains, observation layout, action scale).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch
from torch import nn

from switch_app.atomic import atomic_write
from switch_app.motion.manifest import BUILTIN, BUILTIN_NAMES

_EPS = 1e-2  # rsl_rl EmpiricalNormalization default eps


class PolicyError(ValueError):
    """A policy file cannot be loaded."""


class ActorMLP(nn.Module):
    """Normaliser + MLP (ELU) mapping actor observations (B, D) to actions (B, 29)."""

    def __init__(self, weights: list[tuple[torch.Tensor, torch.Tensor]], mean, std, eps=_EPS):
        super().__init__()
        layers: list[nn.Module] = []
        for i, (w, b) in enumerate(weights):
            lin = nn.Linear(w.shape[1], w.shape[0])
            lin.weight.data.copy_(w)
            lin.bias.data.copy_(b)
            layers.append(lin)
            if i < len(weights) - 1:
                layers.append(nn.ELU())
        self.mlp = nn.Sequential(*layers)
        self.register_buffer("mean", mean.reshape(1, -1).float())
        self.register_buffer("std", std.reshape(1, -1).float())
        self.eps = float(eps)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Return deterministic actions for observations."""
        return self.mlp((obs - self.mean) / (self.std + self.eps))


def _actor_weights(state: dict, path: Path) -> list[tuple[torch.Tensor, torch.Tensor]]:
    idx = sorted(
        int(k.split(".")[1]) for k in state if k.startswith("mlp.") and k.endswith("weight")
    )
    if not idx:
        raise PolicyError(f"{path}: actor: no mlp.*.weight tensors")
    return [(state[f"mlp.{i}.weight"], state[f"mlp.{i}.bias"]) for i in idx]


class Policy:
    """A loaded tracking policy: ``act(obs) -> actions`` plus its metadata."""

    def __init__(self, actor: ActorMLP, metadata: dict, source: Path, config: dict | None = None):
        self.actor, self.metadata, self.source = actor.eval(), metadata, source
        self.config = config
        """The training config saved with the checkpoint (None if it has none)."""
        self.obs_dim = int(actor.mean.shape[1])
        self._onnx = None

    @classmethod
    def load(cls, path: Path) -> Policy:
        """Load a shipped (or training) checkpoint with ``weights_only=True``."""
        path = Path(path)
        if not path.is_file():
            raise PolicyError(f"{path}: policy file not found")
        try:
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:  # noqa: BLE001 - torch raises many types for a bad file
            raise PolicyError(f"{path}: cannot read policy (truncated or corrupt?): {e}") from e
        if not isinstance(ckpt, dict) or "actor" not in ckpt or "metadata" not in ckpt:
            raise PolicyError(f"{path}: not a Switch policy checkpoint (needs actor, metadata)")
        state = ckpt["actor"]
        mean = state.get("obs_normalizer._mean")
        std = state.get("obs_normalizer._std")
        if mean is None:  # trained without a normaliser
            d = _actor_weights(state, path)[0][0].shape[1]
            mean, std = torch.zeros(d), torch.ones(d) - _EPS
        actor = ActorMLP(_actor_weights(state, path), mean, std)
        meta = dict(ckpt["metadata"])
        meta["iteration"] = int(ckpt.get("iteration", -1))
        meta["env_steps"] = int(ckpt.get("env_steps", -1))
        return cls(actor, meta, path, ckpt.get("config"))

    def trained_motions(self) -> str:
        """Name the built-in library this policy was trained on, to run it on by default.

        ``library_name`` from the metadata when it is a built-in library (``BUILTIN_NAMES``);
        ``builtin`` for a policy written before the name was recorded. A policy trained on a
        library folder raises PolicyError: the folder must be named (``--motions``).
        """
        name = self.metadata.get("library_name", BUILTIN)
        if name not in BUILTIN_NAMES:
            raise PolicyError(
                f"{self.source}: trained on the library '{name}', which is not built in; "
                f"pass its folder with --motions"
            )
        return name

    @torch.inference_mode()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Return actions (B, 29) for observations (B, D) with torch."""
        if self._onnx is not None:
            return self._onnx.run(None, {"obs": obs.astype(np.float32)})[0]
        return self.actor(torch.as_tensor(obs, dtype=torch.float32)).numpy()

    def export_onnx(self, path: Path) -> Path:
        """Write the actor to ONNX with the metadata as model properties (atomic)."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        torch.onnx.export(
            self.actor,
            (torch.zeros(1, self.obs_dim),),
            str(tmp),
            input_names=["obs"],
            output_names=["actions"],
            dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}},
            dynamo=False,
        )
        write_onnx_metadata(tmp, self.metadata)
        os.replace(tmp, path)
        return path

    def use_onnx(self, path: Path) -> None:
        """Run inference with ONNX Runtime on ``path`` instead of torch."""
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        self._onnx = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


SCHEDULER_KEY = "scheduler"
"""Metadata entry with the scheduler settings a policy is deployed with: ``SchedulerCfg``
field names to JSON values (lists for tuples). The runtime applies each where its caller
left the field at ``SchedulerCfg``'s default; a policy that strays further from roll_over's
reference than from the others carries ``recovery_B`` and ``recovery_B_skills``."""


def set_scheduler_settings(path: Path, settings: dict) -> None:
    """Record ``settings`` as the scheduler settings of the checkpoint at ``path`` (atomic).

    Replaces the ones recorded before (``{}`` clears them); ``metadata.json`` beside the
    checkpoint, when there is one, gets the same entry. Values must be JSON scalars or lists.
    """
    path = Path(path)
    Policy.load(path)  # a readable policy, or PolicyError naming the file
    for key, value in settings.items():
        items = value if isinstance(value, list | tuple) else [value]
        if not all(v is None or isinstance(v, bool | int | float | str) for v in items):
            raise PolicyError(f"{path}: scheduler setting '{key}' = {value!r}: not a JSON value")
    plain = {k: list(v) if isinstance(v, tuple) else v for k, v in settings.items()}
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    ckpt["metadata"] = {**ckpt["metadata"], SCHEDULER_KEY: plain}
    with atomic_write(path) as fh:
        torch.save(ckpt, fh)
    side = path.with_name("metadata.json")
    if side.is_file():
        meta = json.loads(side.read_text())
        meta[SCHEDULER_KEY] = plain
        with atomic_write(side, "w") as fh:
            fh.write(json.dumps(meta, indent=2) + "\n")


def write_onnx_metadata(path: Path, metadata: dict) -> None:
    """Store ``metadata`` in the ONNX model at ``path`` as JSON model properties, in place.

    What ``onnx_metadata`` reads back; the runtime tells a stale export by its ``iteration``
    and ``env_steps``.
    """
    import onnx

    model = onnx.load(str(path))
    for key, value in metadata.items():
        prop = model.metadata_props.add()
        prop.key, prop.value = str(key), json.dumps(value)
    onnx.save(model, str(path))


def onnx_metadata(path: Path) -> dict:
    """Return the metadata stored in an exported ONNX policy."""
    import onnx

    model = onnx.load(str(path))
    return {p.key: json.loads(p.value) for p in model.metadata_props}
