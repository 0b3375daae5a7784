"""``switch fallen``: collect the states real falls leave the robot in, for training (layer: cli).

Examples::

    switch fallen --policy policies/default --out robots/g1/fallen_states.npz
    switch fallen --policy policies/default --count 50 --seed 1 --out /tmp/heldout.npz --json

Pushes the running robot over (500 N, random direction) and keeps the state the online
scheduler starts each recovery from, placed relative to the reference it lays on the robot.
Training reads the file through ``--train.env.lying-start.fallen-states`` (the switch preset
uses ``robots/g1/fallen_states.npz``): lying resets then start from real falls.
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

from tqdm import tqdm

from switch_app.eval.fallen import FallenCollectCfg, collect_fallen_states
from switch_app.eval.trials import landing
from switch_app.motion.manifest import load_library
from switch_app.policy.policy import Policy, PolicyError
from switch_app.sim.fallen import save_fallen_states


@dataclass(frozen=True)
class FallenConfig:
    """Collect fallen states (robot at rest after a push and damping) from the runtime."""

    policy: Path = Path("policies/default")
    """Checkpoint file or run folder (its checkpoint.pt) that plays the skills before the push
    and tries each get-up (a failed get-up's next recovery entry is kept too)."""
    out: Path = Path("robots/g1/fallen_states.npz")
    """Where to write the states (npz, written atomically)."""
    motions: str | None = None
    """'builtin', 'builtin-roll' (with roll_over), a library folder or a library.toml file.
    None: the built-in library the policy was trained on."""
    collect: FallenCollectCfg = field(default_factory=FallenCollectCfg)
    """Count, push force and timing, start skills, seed."""
    json: bool = False
    """Print a JSON summary instead of text."""
    progress_bar: bool = True
    """Show a tqdm bar over the states collected."""


def _checkpoint(path: Path) -> Path:
    path = path / "checkpoint.pt" if path.is_dir() else path
    if not path.is_file():
        raise SystemExit(f"switch fallen: error: no policy checkpoint at {path}")
    return path


def run_fallen(cfg: FallenConfig) -> dict:
    """Collect, write ``cfg.out`` and print a summary; return it."""
    from switch_app.eval.runtime import Runtime

    ckpt = _checkpoint(cfg.policy)
    try:
        motions = cfg.motions or Policy.load(ckpt).trained_motions()
    except PolicyError as e:
        raise SystemExit(f"switch fallen: error: {e}") from None
    runtime = Runtime.from_checkpoint(ckpt, load_library(motions))
    bar = tqdm(total=cfg.collect.count, unit="state", disable=not cfg.progress_bar)
    try:
        states = collect_fallen_states(runtime, cfg.collect, progress=bar.update)
    except ValueError as e:
        raise SystemExit(f"switch fallen: error: {e}") from None
    finally:
        bar.close()
        runtime.close()
    states = replace(states, meta={**states.meta, "policy": str(ckpt), "motions": motions})
    save_fallen_states(states, cfg.out)
    landed = Counter(landing(q) for q in states.qpos[:, 3:7])  # as push-recovery reports it
    summary = {
        "out": str(cfg.out),
        "count": len(states),
        "episodes": states.meta["episodes"],
        "on_back": landed["back"],
        "on_front": landed["front"],
        "on_side": landed["side"],
        "from_skills": states.meta["skills"],
    }
    if cfg.json:
        print(json.dumps(summary, indent=1))
    else:
        print(
            f"wrote {summary['count']} fallen states from {summary['episodes']} pushes to "
            f"{cfg.out}: {summary['on_back']} on the back, {summary['on_side']} on a side, "
            f"{summary['on_front']} on the front",
            file=sys.stderr,
        )
    return summary
