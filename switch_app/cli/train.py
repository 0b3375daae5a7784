"""``switch train``: train a tracking policy on a motion library with a preset (layer: cli).

Examples::

    switch train --motions builtin --preset switch --out policies/switch
    switch train --motions my_lib --preset base --out policies/base --steps 2000000 --num-envs 128
    switch train --motions builtin --out policies/switch --resume          # continue a run
    switch train --motions builtin --out policies/v2 --init-from policies/v1/train_state.pt
    switch train --motions builtin --out policies/x --train.ppo.learning-rate 3e-4 --json

Every field of the TrainConfig tree is overridable as ``--train.<path>``; ``--preset`` sets
``train.ablation`` (the paper's Base / +SG / +B / Switch rows).
"""

from __future__ import annotations

import dataclasses
import json
import signal
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np
import tyro

from switch_app.graph import load_or_build, path_usage
from switch_app.motion.library import MotionLibrary
from switch_app.motion.manifest import load_library
from switch_app.policy.policy import SCHEDULER_KEY
from switch_app.train.checkpoint import CheckpointError
from switch_app.train.config import PRESETS, AblationCfg, TrainConfig
from switch_app.train.export import export_onnx
from switch_app.train.runner import TRAIN_STATE, Runner
from switch_app.train.sampling import EDGE_COLUMNS, edges_from_graph, edges_hash

# RewardTerm.func is a plain function: tyro keeps it fixed but warns once per term (also when
# `switch` parses this module's config, hence module level).
_FUNC_WARNING = r"The field `train\.env\.reward\.terms\..*\.func`"
warnings.filterwarnings("ignore", message=_FUNC_WARNING, category=UserWarning)

PresetName = Literal["base", "base_sg", "base_sg_b", "switch"]
SUMMARY_KEYS = (
    "episode_return",
    "episode_length",
    "error/mpbpe",
    "error/g_mpbpe",
    "error/mpjpe",
    "steps_per_s",
    "learning_rate",
    "approx_kl",
)


@dataclass(frozen=True)
class TrainCommandConfig:
    """Train a whole-body tracking policy with PPO (rsl_rl) on a motion library."""

    out: Path
    """Run folder, e.g. policies/NAME: checkpoint.pt (shipped), train_state.pt (resume), logs."""
    motions: str = "builtin"
    """'builtin' (or 'builtin-roll', with roll_over), a library folder or a library.toml file."""
    preset: PresetName | None = None
    """Ablation preset: base, base_sg, base_sg_b or switch (None: train.ablation, = switch)."""
    steps: int | None = None
    """Env-step budget (None: train.total_steps)."""
    num_envs: int | None = None
    """Parallel envs (None: train.env.num_envs)."""
    stop_at: int | None = None
    """Pause after this many env steps in all (the curricula still span --steps; continue
    later with --resume). For equal-budget probes and slices of a long run."""
    resume: bool = False
    """Continue the run in --out from its train_state.pt (same iteration, optimiser, RNG)."""
    overwrite: bool = False
    """Start afresh even if --out already holds a train_state.pt."""
    init_from: Path | None = None
    """Warm start: a new run from another run's weights (checkpoint.pt or train_state.pt),
    e.g. after editing the motions; fresh optimiser, counters and curricula (see
    --train.curriculum.ramp 0 0 to hold them at their final values)."""
    edges: Path | None = None
    """Cross-skill edges as .npy/.csv (E, 5): p, i, q, j, n_buffer (None: the skill graph's)."""
    graph_cache: Path | None = None
    """Skill-graph cache folder (None: the repository's graph_cache/)."""
    onnx: bool = True
    """Also export the final policy to --out/policy.onnx (+ metadata.json)."""
    json: bool = False
    """Print a JSON summary at the end instead of a text line."""
    train: TrainConfig = field(default_factory=PRESETS["switch"])
    """The full training config; any nested field is overridable."""


def resolve_train_config(cmd: TrainCommandConfig) -> TrainConfig:
    """Apply --preset, --steps and --num-envs to ``cmd.train``; refuse a conflicting ablation."""
    cfg = cmd.train
    if cmd.preset is not None:
        wanted = PRESETS[cmd.preset]().ablation
        if cfg.ablation not in (AblationCfg(), wanted):
            raise SystemExit(
                f"switch train: error: --preset {cmd.preset} sets train.ablation to "
                f"{wanted}, but --train.ablation.* asked for {cfg.ablation}; use one"
            )
        cfg = replace(cfg, ablation=wanted)
    if cmd.steps is not None:
        cfg = replace(cfg, total_steps=cmd.steps)
    if cmd.num_envs is not None:
        cfg = replace(cfg, env=replace(cfg.env, num_envs=cmd.num_envs))
    return cfg


def load_edges(
    cmd: TrainCommandConfig, library: MotionLibrary, usage: bool = False
) -> tuple[np.ndarray, str, np.ndarray | None]:
    """Return (edges (E, 5), ``edges_hash``, usage): the skill graph's or an --edges file's.

    ``usage`` asks for each graph edge's ``path_usage`` (None for an --edges file, which
    has no graph to plan on; ``--train.sampling.path-ratio`` then refuses it).
    """
    if cmd.edges is None:
        graph, _, _ = load_or_build(library, cache_dir=cmd.graph_cache)
        edges = edges_from_graph(graph)
        return edges, edges_hash(edges), path_usage(graph) if usage else None
    if usage:
        raise SystemExit(
            f"switch train: error: --train.sampling.path-ratio weighs edges by the skill "
            f"graph's shortest paths; {cmd.edges} (--edges) has no graph to plan on"
        )
    path = cmd.edges
    try:
        raw = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, delimiter=",", ndmin=2)
    except (OSError, ValueError) as e:
        raise SystemExit(f"switch train: error: {path}: cannot read edges: {e}") from None
    if raw.ndim != 2 or raw.shape[1] != len(EDGE_COLUMNS):
        raise SystemExit(
            f"switch train: error: {path}: edges must be (E, 5) "
            f"{', '.join(EDGE_COLUMNS)}; got shape {raw.shape}"
        )
    edges = np.ascontiguousarray(raw, dtype=np.int64)
    return edges, edges_hash(edges), None


def check_run_folder(cmd: TrainCommandConfig) -> Path:
    """Return --out's train_state.pt; refuse to clobber a run or to resume a missing one."""
    state = cmd.out / TRAIN_STATE
    if state.exists() and not (cmd.resume or cmd.overwrite):
        raise SystemExit(
            f"switch train: error: {state} exists; pass --resume to continue the "
            "run or --overwrite to start afresh"
        )
    if cmd.resume and cmd.init_from is not None:
        raise SystemExit(
            "switch train: error: --resume continues a run, --init-from starts one; use one"
        )
    if cmd.resume and not state.exists():
        raise SystemExit(f"switch train: error: --resume: {state} not found")
    return state


def run_train(cmd: TrainCommandConfig) -> dict:
    """Train (or resume) and return the JSON-ready summary."""
    cfg = resolve_train_config(cmd)
    state = check_run_folder(cmd)
    library = load_library(cmd.motions)
    start = time.monotonic()
    edges, graph_hash, usage = load_edges(cmd, library, usage=cfg.sampling.path_ratio > 0)
    runner = Runner(cfg, library, edges, cmd.out, graph_hash=graph_hash, edge_usage=usage)
    # SIGTERM (kill, a job scheduler) saves the checkpoints like Ctrl-C does.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        if cmd.resume:
            runner.load(state)
        elif cmd.init_from is not None:
            runner.init_from(cmd.init_from)
            if taken := runner.metadata.get(SCHEDULER_KEY):
                print(
                    f"switch train: scheduler settings from {cmd.init_from}: {taken}",
                    file=sys.stderr,
                )
        result = runner.learn(cmd.stop_at)
    except CheckpointError as e:
        raise SystemExit(f"switch train: error: {e}") from None
    finally:
        runner.close()
    if cmd.onnx:
        onnx = export_onnx(Path(result["files"]["policy"]), cmd.out / "policy.onnx")
        result["files"]["onnx"] = str(onnx)
    summary = {
        "out": str(cmd.out),
        "motions": cmd.motions,
        "library_hash": runner.metadata["library_hash"],
        "graph_hash": graph_hash,
        "ablation": dataclasses.asdict(cfg.ablation),
        "iterations": result["iteration"],
        "env_steps": result["env_steps"],
        "wall_s": round(time.monotonic() - start, 1),
        "final": {k: result["last"].get(k) for k in SUMMARY_KEYS},
        "files": result["files"],
    }
    f = summary["final"]
    text = (
        f"trained {summary['env_steps']} steps in {summary['wall_s']} s -> "
        f"{result['files']['policy']} (return {f['episode_return']}, mpbpe {f['error/mpbpe']})"
    )
    print(
        json.dumps(summary, indent=2) if cmd.json else text,
        file=sys.stdout if cmd.json else sys.stderr,
    )
    return summary


def main(args: Sequence[str] | None = None) -> None:
    """Parse ``switch train`` arguments and run."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_FUNC_WARNING, category=UserWarning)
        cmd = tyro.cli(
            TrainCommandConfig, args=args, prog="switch train", config=(tyro.conf.AvoidSubcommands,)
        )
    run_train(cmd)


if __name__ == "__main__":
    main()
