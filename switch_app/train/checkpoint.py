"""Training and shipped-policy checkpoints: atomic save, safe load, layout checks (layer: train).

A checkpoint is a plain dict of tensors and primitive containers, so it loads with
``torch.load(..., weights_only=True)`` (no pickled classes). Both kinds carry:

- ``format`` = ``FORMAT``, ``version``, ``kind`` (``"training"`` or ``"policy"``)
- ``actor`` (state dict; includes the normaliser buffers) and ``obs_normalizer``
  (``mean``/``std``/``count``/``eps`` tensors, for consumers without rsl_rl)
- ``metadata``: ``obs_layout`` (``TrackingEnv.obs_layout()``), ``action`` (joint names, scale,
  default pose, mode, dt), ``obs_dim``, ``robot_hash``, ``library_hash``, ``graph_hash``,
  ``library_name``, ``skill_names``, ``ablation``
- ``config`` (the resolved TrainConfig as a dict), ``iteration``, ``env_steps``

A training checkpoint adds ``critic``, ``optimizer``, ``learning_rate``, ``sampler``
(failure EMAs), ``rng`` (torch + numpy generator states) and ``progress`` and is written as
``train_state.pt`` (git-ignored). The shipped ``checkpoint.pt`` has none of these (a few MB);
its metadata keeps the learning rate (``policy_checkpoint``).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import torch

from switch_app.atomic import atomic_write
from switch_app.robot.g1 import RobotCfg

FORMAT = "switch-policy-checkpoint"
VERSION = 1
TRAINING, POLICY = "training", "policy"
_REQUIRED = ("format", "version", "kind", "actor", "obs_normalizer", "metadata", "iteration")
_TRAINING_ONLY = ("critic", "optimizer", "learning_rate", "sampler", "rng", "progress")
_TRAINING_OPTIONAL = ("anchor",)
"""Kept in a training checkpoint when the run has one, never shipped (``anchor_decay``)."""


class CheckpointError(ValueError):
    """A checkpoint cannot be read or does not fit the env it is loaded into."""


def robot_cfg_hash(cfg: RobotCfg) -> str:
    """Return a sha256 over the robot facts a policy depends on (joints, gains, pose, bodies)."""
    h = hashlib.sha256()
    for name in ("joint_names", "tracked_bodies", "feet", "vr_points", "upper_body"):
        h.update(json.dumps(list(getattr(cfg, name))).encode())
    for name in ("kp", "kd", "effort_limit", "velocity_limit", "action_scale", "default_joint_pos"):
        h.update(np.ascontiguousarray(getattr(cfg, name), dtype=np.float64).tobytes())
    h.update(json.dumps(cfg.head_site, sort_keys=True, default=list).encode())
    return h.hexdigest()


def plain(obj: object) -> object:
    """Return ``obj`` with tuples as lists and numpy values as Python ones (JSON-comparable)."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray | np.generic):
        return obj.tolist()
    return obj


def save_checkpoint(path: Path, payload: dict) -> Path:
    """Write ``payload`` to ``path`` atomically (temp file in the same folder + os.replace)."""
    path = Path(path)
    with atomic_write(path) as f:
        torch.save(payload, f)
    return path


def load_checkpoint(path: Path, kind: str | None = None) -> dict:
    """Read a checkpoint with ``weights_only=True``; raise CheckpointError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many types for a bad file
        raise CheckpointError(
            f"{path}: cannot read checkpoint (truncated or corrupt file?): {type(e).__name__}: {e}"
        ) from e
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a Switch checkpoint (no format '{FORMAT}')")
    if ckpt.get("version") != VERSION:
        raise CheckpointError(
            f"{path}: checkpoint version {ckpt.get('version')}, expected {VERSION}"
        )
    missing = [
        k for k in _REQUIRED + (_TRAINING_ONLY if ckpt["kind"] == TRAINING else ()) if k not in ckpt
    ]
    if missing:
        raise CheckpointError(f"{path}: checkpoint is missing {missing}")
    if kind is not None and ckpt["kind"] != kind:
        raise CheckpointError(f"{path}: a '{ckpt['kind']}' checkpoint, expected '{kind}'")
    return ckpt


def first_difference(saved: object, current: object, where: str) -> str | None:
    """Return ``where.path: checkpoint X, env Y`` for the first differing leaf, else None."""
    saved, current = plain(saved), plain(current)
    if isinstance(saved, dict) and isinstance(current, dict):
        for k in sorted(set(saved) | set(current)):
            if k not in saved or k not in current:
                side = "env" if k not in saved else "checkpoint"
                return f"{where}.{k}: only in the {side}"
            d = first_difference(saved[k], current[k], f"{where}.{k}")
            if d:
                return d
        return None
    if isinstance(saved, list) and isinstance(current, list) and len(saved) == len(current):
        for i, (a, b) in enumerate(zip(saved, current, strict=True)):
            d = first_difference(a, b, f"{where}[{i}]")
            if d:
                return d
        return None
    return None if saved == current else f"{where}: checkpoint {saved!r}, env {current!r}"


def check_compatible(ckpt: dict, path: Path, metadata: dict, fields: tuple[str, ...]) -> None:
    """Refuse a checkpoint whose ``metadata[field]`` differs from the env's, naming both."""
    for name in fields:
        old = ckpt["metadata"].get(name)
        d = first_difference(old, metadata.get(name), name)
        if d:
            if name == "graph_hash" and not str(old).startswith("edges-"):
                d += (
                    " (written before graph_hash named the training edges; start a new run "
                    "from it with --init-from)"
                )
            raise CheckpointError(f"{path}: checkpoint does not match this env: {d}")


def normalizer_stats(model: torch.nn.Module) -> dict:
    """Return the empirical normaliser's mean/std/count/eps of an rsl_rl model (or empty)."""
    norm = getattr(model, "obs_normalizer", None)
    if norm is None or not hasattr(norm, "_mean"):
        return {}
    return {
        "mean": norm._mean.detach().cpu().squeeze(0).clone(),
        "std": norm._std.detach().cpu().squeeze(0).clone(),
        "count": norm.count.detach().cpu().clone(),
        "eps": float(norm.eps),
    }


def policy_checkpoint(training: dict) -> dict:
    """Strip a training checkpoint to the shipped policy (weights, normaliser, metadata).

    The (adaptive) learning rate the run was at goes into the metadata as
    ``learning_rate``, a float: a fine-tune of the shipped file (``--init-from``) starts
    there, where at the configured 1e-3 its first actor update moved the policy by a KL of
    34-40 (sessions 30-31; about 0.03 from a training checkpoint's rate).
    """
    out = {k: v for k, v in training.items() if k not in _TRAINING_ONLY + _TRAINING_OPTIONAL}
    out["kind"] = POLICY
    if "learning_rate" in training:
        out["metadata"] = {
            **training["metadata"],
            "learning_rate": float(training["learning_rate"]),
        }
    return out


def numpy_rng_state(rng: np.random.Generator) -> dict:
    """Return a numpy Generator's state (a dict of str/int; weights_only keeps big ints)."""
    return dict(rng.bit_generator.state)


def set_numpy_rng_state(rng: np.random.Generator, state: dict) -> None:
    """Restore a state saved by ``numpy_rng_state``."""
    rng.bit_generator.state = state
