r"""``switch widen``: a training state with wider networks, to ``--resume`` from (layer: cli).

Examples::

    mkdir -p runs/wide && cp runs/base/{train_log.csv,config.json,metadata.json} runs/wide/
    switch widen --state runs/base/train_state.pt --out runs/wide/train_state.pt \
        --actor-hidden-dims 512 256 --critic-hidden-dims 512 256
    switch train ... --resume --out runs/wide \
        --train.ppo.actor-hidden-dims 512 256 --train.ppo.critic-hidden-dims 512 256

The widened networks compute what the old ones did (``switch_app.train.widen``); the run goes
on with its optimiser, sampler, curricula and counters.

A shipped checkpoint (``checkpoint.pt``, the actor only) widens too, for a warm start whose
critic starts fresh at the run's size::

    switch widen --state policies/default/checkpoint.pt --out runs/wide77.pt
    switch train ... --init-from runs/wide77.pt --train.critic-warmup-steps 200000 \
        --train.ppo.actor-hidden-dims 512 256 --train.ppo.critic-hidden-dims 512 256

``--lookahead`` grows the observation instead (or as well): the reference 10 and 25 policy
steps on, read through zero-weight inputs, so the resumed run starts from the same policy::

    switch widen --state runs/base/train_state.pt --out runs/ahead/train_state.pt \
        --actor-hidden-dims 512 256 --critic-hidden-dims 512 256 --lookahead 10 25
    switch train ... --resume --out runs/ahead --train.env.obs.lookahead 10 25
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from switch_app.train import checkpoint as ckpt_io
from switch_app.train.widen import (
    WidenError,
    hidden_dims,
    widen_inputs,
    widen_policy,
    widen_state,
)


@dataclass(frozen=True)
class WidenConfig:
    """Widen a train state's actor and critic MLPs, or a checkpoint's actor, function-preserving."""

    state: Path
    """Training state (a run folder's train_state.pt) or shipped checkpoint (checkpoint.pt)
    to widen; it is left as it is."""
    out: Path
    """Where to write the widened state (atomically); must differ from ``state``."""
    actor_hidden_dims: tuple[int, ...] = (512, 256)
    """New actor hidden sizes: as many layers as now, none narrower."""
    critic_hidden_dims: tuple[int, ...] = (512, 256)
    """New critic hidden sizes: as many layers as now, none narrower (a training state only;
    a shipped checkpoint has no critic)."""
    lookahead: tuple[int, ...] = ()
    """Also add these reference lookahead steps to the actor's observation (zero-weight
    inputs; ``ObsCfg.lookahead``). Resume with the same ``--train.env.obs.lookahead``."""
    seed: int = 0
    """Seed of the new units' incoming weights."""
    json: bool = False
    """Print a JSON summary instead of text."""


def run_widen(cfg: WidenConfig) -> dict:
    """Widen ``cfg.state`` into ``cfg.out`` and print what changed; return the summary."""
    if Path(cfg.out).resolve() == Path(cfg.state).resolve():
        raise SystemExit(f"switch widen: error: --out {cfg.out} is --state; write a new file")
    try:
        state = ckpt_io.load_checkpoint(cfg.state)  # errors name the file
    except ckpt_io.CheckpointError as e:
        raise SystemExit(f"switch widen: error: {e}") from None
    training = state["kind"] == ckpt_io.TRAINING
    nets = ("actor", "critic") if training else ("actor",)
    try:
        if training:
            wide = widen_state(state, cfg.actor_hidden_dims, cfg.critic_hidden_dims, cfg.seed)
        else:
            wide = widen_policy(state, cfg.actor_hidden_dims, cfg.seed)
        if cfg.lookahead:
            wide = widen_inputs(wide, cfg.lookahead)
    except WidenError as e:
        raise SystemExit(f"switch widen: error: {cfg.state}: {e}") from None
    ckpt_io.save_checkpoint(cfg.out, wide)
    summary = {
        "state": str(cfg.state),
        "out": str(cfg.out),
        "kind": state["kind"],
        "env_steps": int(state["env_steps"]),
        "obs_dim": [int(state["metadata"]["obs_dim"]), int(wide["metadata"]["obs_dim"])],
        **{
            f"{net}_hidden_dims": [list(hidden_dims(state[net])), list(hidden_dims(wide[net]))]
            for net in nets
        },
        **{
            f"{net}_parameters": [sum(v.numel() for v in s[net].values()) for s in (state, wide)]
            for net in nets
        },
    }
    if cfg.json:
        print(json.dumps(summary, indent=2))
    else:
        for net in nets:
            (a, b), (n, m) = summary[f"{net}_hidden_dims"], summary[f"{net}_parameters"]
            print(f"{net}: hidden {a} -> {b}, {n} -> {m} parameters")
        a, b = summary["obs_dim"]
        if a != b:
            steps = " ".join(str(k) for k in cfg.lookahead)
            print(f"actor observation: {a} -> {b} (--train.env.obs.lookahead {steps})")
        how = "resume it" if training else "warm-start from it (--init-from; no critic)"
        print(f"wrote {cfg.out} (at {summary['env_steps']} env steps); {how} with the new")
        print("dims: --train.ppo.actor-hidden-dims ... --train.ppo.critic-hidden-dims ...")
    return summary
