"""Short-budget ablation study on the built-in library (issue 8): Base, +SG, +SG+B, Switch.

Trains each preset from scratch with the same env-step budget and `switch train`'s default PPO
settings (the recipe of policies/default/TRAINING.md), then evaluates them side by side with
`switch eval`.
Every step is the documented CLI, so the README's table can be reproduced command by command.
A preset whose checkpoint already reached the budget is not retrained; a partial one resumes.

    OMP_NUM_THREADS=1 OMP_WAIT_POLICY=PASSIVE python benchmarks/ablation_study.py \
        --steps 2000000 --out policies/ablation --trials 10
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path

PRESETS = ("base", "base_sg", "base_sg_b", "switch")


def trained_steps(run: Path) -> int:
    """Return the env steps of a run's checkpoint.pt (0 if there is none)."""
    import torch

    ckpt = run / "checkpoint.pt"
    if not ckpt.exists():
        return 0
    return int(torch.load(ckpt, map_location="cpu", weights_only=True).get("env_steps", 0))


def run(cmd: str) -> None:
    """Echo and run one CLI command; stop the study if it fails."""
    print(f"$ {cmd}", flush=True)
    rc = subprocess.call(shlex.split(cmd))
    if rc != 0:
        sys.exit(f"command failed with exit status {rc}: {cmd}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2_000_000, help="env steps per preset")
    ap.add_argument("--out", type=Path, default=Path("policies/ablation"))
    ap.add_argument("--presets", default=",".join(PRESETS))
    ap.add_argument("--trials", type=int, default=10, help="trials per level in the eval")
    ap.add_argument("--nthread", type=int, default=1, help="rollout threads while training")
    ap.add_argument("--workers", type=int, default=1, help="eval worker processes")
    ap.add_argument("--eval-only", action="store_true", help="skip training")
    a = ap.parse_args()
    presets = [p for p in a.presets.split(",") if p]
    if not a.eval_only:
        for p in presets:
            out = a.out / p
            if trained_steps(out) >= a.steps:
                print(f"{p}: {out}/checkpoint.pt already has the budget, not retrained")
                continue
            resume = " --resume" if (out / "train_state.pt").exists() else ""
            run(
                f"switch train --motions builtin --preset {p} --out {out} --steps {a.steps} "
                f"--train.env.nthread {a.nthread}{resume}"
            )
    policies = " ".join(f"--policy {a.out / p}" for p in presets)
    run(
        f"switch eval {policies} --levels easy,medium,hard --trials {a.trials} "
        f"--workers {a.workers} --out {a.out / 'eval'}"
    )


if __name__ == "__main__":
    main()
