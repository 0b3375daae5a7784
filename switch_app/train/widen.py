"""Widen a training state's actor and critic MLPs without changing what they compute (layer: train).

A resumed run keeps its optimiser, sampler and curricula (``--resume``); a warm start with
``--init-from`` resets them. Neither can change the network's size. ``widen_state`` grows every
hidden layer of the rsl_rl MLPs (``mlp.0``, ``mlp.2``, ... with an activation between) to wider
ones, function-preserving (the zero-init variant of Net2WiderNet, Chen et al. 2016):

- a new unit's incoming weights are drawn at the std of its layer's old weights (its bias 0),
  so it computes something and its outgoing weights get gradients;
- every weight reading a new unit is 0, so the old units, and the outputs, are unchanged;
- Adam's moments of new entries are 0 (the old ones are kept), and the anchor of an anchored
  fine-tune gets the new entries' initial values.

``widen_policy`` does the same to a shipped checkpoint (``checkpoint.pt``: the actor only),
for a warm start with ``--init-from`` whose critic starts fresh (``critic_warmup_steps``).

``widen_inputs`` adds observation terms the same way: the actor's (and critic's) first layer
gets zero columns for the reference lookahead (``ObsCfg.lookahead``), which the layout puts
at the end of the guidance, so the policy acts as before and learns to read them. Their
anchor entries are NaN, which the anchored update reads as "free": the elastic pull of an
anchored fine-tune would otherwise hold the new columns at 0.

Session 40 measured it on v117's 3.29 M state (256 x 128 -> 512 x 256, resumed with the same
command): 131 of 150 level trials on seed 4 at 5.97 M, where the narrow run fell to 101 at
5.94 M, its get_up rise forgotten.
"""

from __future__ import annotations

import re

import torch

from switch_app.sim.observations import ObsCfg, layout
from switch_app.train.checkpoint import plain

_LINEAR = re.compile(r"^mlp\.(\d+)\.weight$")


class WidenError(ValueError):
    """The state cannot be widened as asked; the message names the network and the layer."""


def hidden_dims(net: dict[str, torch.Tensor]) -> tuple[int, ...]:
    """Return the hidden layer sizes of an rsl_rl MLP state dict (``mlp.K.weight`` rows)."""
    layers = _linear_layers(net)
    return tuple(int(net[f"mlp.{k}.weight"].shape[0]) for k in layers[:-1])


def _linear_layers(net: dict[str, torch.Tensor]) -> list[int]:
    layers = sorted(int(m[1]) for key in net if (m := _LINEAR.match(key)))
    if len(layers) < 2:
        raise WidenError("no MLP with a hidden layer ('mlp.K.weight' keys) in the state")
    return layers


def _widen_net(
    net: dict[str, torch.Tensor], dims: tuple[int, ...], name: str, gen: torch.Generator
) -> dict[str, torch.Tensor]:
    """Return a copy of ``net`` with hidden sizes ``dims``, computing the same function."""
    old = hidden_dims(net)
    if len(dims) != len(old):
        raise WidenError(f"{name}: {len(old)} hidden layers {old}, asked for {len(dims)} {dims}")
    if any(d < o for d, o in zip(dims, old, strict=True)):
        raise WidenError(f"{name}: hidden sizes {dims} must not be narrower than {old}")
    out = dict(net)
    layers = _linear_layers(net)
    sizes_in = [int(net[f"mlp.{layers[0]}.weight"].shape[1]), *dims]
    sizes_out = [*dims, int(net[f"mlp.{layers[-1]}.weight"].shape[0])]
    for k, rows, cols in zip(layers, sizes_out, sizes_in, strict=True):
        w, b = net[f"mlp.{k}.weight"], net[f"mlp.{k}.bias"]
        r0, c0 = w.shape
        new_w = _into_corner(torch.zeros(rows, cols, dtype=w.dtype), w)  # reading new units: 0
        new_w[r0:, :c0] = torch.randn(rows - r0, c0, generator=gen, dtype=w.dtype) * w.std()
        out[f"mlp.{k}.weight"] = new_w
        out[f"mlp.{k}.bias"] = _into_corner(torch.zeros(rows, dtype=b.dtype), b)
    return out


def _is_parameter(key: str) -> bool:
    """Return whether the optimiser holds this entry (the normaliser's buffers it does not)."""
    return not key.startswith("obs_normalizer.")


def _into_corner(target: torch.Tensor, old: torch.Tensor) -> torch.Tensor:
    """Write ``old`` into the leading corner of ``target`` (in place) and return ``target``."""
    target[tuple(slice(0, n) for n in old.shape)] = old
    return target


def _map_moments(state: dict, grow) -> dict:
    """Return the state's optimiser with ``grow(net, key, moment)`` applied to Adam's moments.

    The optimiser's parameter order is the actor's state dict, then the critic's, less the
    observation normaliser's buffers (rsl_rl's PPO); a state whose moments do not line up
    with that is refused.
    """
    params = [(net, k) for net in ("actor", "critic") for k in state[net] if _is_parameter(k)]
    opt = {**state["optimizer"], "state": {}}
    for i, moments in state["optimizer"]["state"].items():
        net, key = params[int(i)]
        if moments["exp_avg"].shape != state[net][key].shape:
            raise WidenError(
                f"optimizer entry {i}: moments of shape {tuple(moments['exp_avg'].shape)} do "
                f"not match {net} '{key}' {tuple(state[net][key].shape)}"
            )
        opt["state"][i] = {
            **moments,
            "exp_avg": grow(net, key, moments["exp_avg"]),
            "exp_avg_sq": grow(net, key, moments["exp_avg_sq"]),
        }
    return opt


def _pad(old: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """Return ``like``'s shape with ``old`` in its leading corner and zeros elsewhere."""
    return _into_corner(torch.zeros_like(like), old)


def widen_state(
    state: dict, actor_dims: tuple[int, ...], critic_dims: tuple[int, ...], seed: int = 0
) -> dict:
    """Return a copy of a training state with wider actor and critic MLPs (see module doc).

    A state whose optimiser moments do not line up with its networks is refused
    (``_map_moments``).
    """
    gen = torch.Generator().manual_seed(seed)
    new = dict(state)
    new["actor"] = _widen_net(state["actor"], tuple(actor_dims), "actor", gen)
    new["critic"] = _widen_net(state["critic"], tuple(critic_dims), "critic", gen)
    if "anchor" in state:  # old entries: the anchor's; new ones: where the widened actor starts
        new["anchor"] = {
            k: _into_corner(new["actor"][k].clone(), v) for k, v in state["anchor"].items()
        }
    new["optimizer"] = _map_moments(state, lambda net, key, m: _pad(m, new[net][key]))
    new["config"] = _with_dims(state["config"], actor_dims, critic_dims)
    return new


def widen_policy(ckpt: dict, actor_dims: tuple[int, ...], seed: int = 0) -> dict:
    """Return a copy of a policy checkpoint with a wider actor MLP, function-preserving.

    A shipped checkpoint has no critic and no optimiser; the run it warm-starts
    (``--init-from``, with the wide dims) builds a fresh critic at its own size.
    """
    gen = torch.Generator().manual_seed(seed)
    new = dict(ckpt)
    new["actor"] = _widen_net(ckpt["actor"], tuple(actor_dims), "actor", gen)
    critic_dims = ckpt["config"]["ppo"]["critic_hidden_dims"]
    new["config"] = _with_dims(ckpt["config"], actor_dims, critic_dims)
    return new


def _with_dims(config: dict, actor_dims, critic_dims) -> dict:
    """Return ``config`` with the PPO hidden sizes replaced (the rest shared)."""
    dims = {"actor_hidden_dims": list(actor_dims), "critic_hidden_dims": list(critic_dims)}
    return {**config, "ppo": {**config["ppo"], **dims}}


def widen_inputs(state: dict, lookahead: tuple[int, ...]) -> dict:
    """Return a copy of a training state or checkpoint whose actor also sees ``lookahead``.

    The new guidance terms' columns of every first layer are 0 (so the networks compute
    what they did), their Adam moments 0 and their anchor entries NaN (free). The layout,
    observation size and config in the state are updated to the new observation.
    """
    meta = state["metadata"]
    old = meta["obs_layout"]
    cfg_old = ObsCfg(**old["cfg"])
    steps = tuple(int(k) for k in lookahead)
    if steps[: len(cfg_old.lookahead)] != cfg_old.lookahead or len(steps) == len(cfg_old.lookahead):
        raise WidenError(
            f"lookahead {list(steps)} must extend the state's {list(cfg_old.lookahead)} "
            "(new steps go after the ones it has)"
        )
    cfg_new = ObsCfg(**{**old["cfg"], "lookahead": steps})
    guidance = dict(old["guidance"])
    new_layout = layout(cfg_new, guidance["ref_keypoints_local"] // 3)
    if plain(layout(cfg_old, guidance["ref_keypoints_local"] // 3)) != plain(old):
        raise WidenError(f"the state's observation layout {old} is not one this code writes")
    at = sum(int(n) for _, n in old["guidance"])
    count = sum(int(n) for _, n in new_layout["guidance"]) - at
    new = dict(state)
    for net in ("actor", "critic"):
        if net in state:
            new[net] = _net_inputs(state[net], at, count)
    if "anchor" in state:
        new["anchor"] = {
            **state["anchor"],
            "mlp.0.weight": _insert_columns(
                state["anchor"]["mlp.0.weight"], at, count, float("nan")
            ),
        }
    if "optimizer" in state:
        new["optimizer"] = _map_moments(
            state,
            lambda net, key, m: _insert_columns(m, at, count, 0.0) if key == "mlp.0.weight" else m,
        )
    new["metadata"] = {
        **meta,
        "obs_layout": plain(new_layout),
        "obs_dim": int(meta["obs_dim"]) + count,
    }
    env = state["config"]["env"]
    obs = {**env["obs"], "lookahead": list(steps)}
    new["config"] = {**state["config"], "env": {**env, "obs": obs}}
    return new


def _net_inputs(net: dict[str, torch.Tensor], at: int, count: int) -> dict[str, torch.Tensor]:
    """Return ``net`` with ``count`` inputs added before input ``at``.

    Their weights are 0; a normaliser gets mean 0 and variance 1 for them (they pass through
    unscaled until it updates).
    """
    out = {**net, "mlp.0.weight": _insert_columns(net["mlp.0.weight"], at, count, 0.0)}
    fill = {"obs_normalizer._mean": 0.0, "obs_normalizer._var": 1.0, "obs_normalizer._std": 1.0}
    for key, value in fill.items():
        if key in net:
            out[key] = _insert_columns(net[key].reshape(1, -1), at, count, value).reshape(
                *net[key].shape[:-1], -1
            )
    return out


def _insert_columns(w: torch.Tensor, at: int, count: int, value: float) -> torch.Tensor:
    """Return ``w`` (rows, cols) with ``count`` columns of ``value`` inserted before ``at``."""
    fill = torch.full((w.shape[0], count), value, dtype=w.dtype)
    return torch.cat([w[:, :at], fill, w[:, at:]], dim=1)
