"""Per-skill survival: which built-in skills a policy (or the zero action) can track alone.

For every skill, K envs start at frames spread evenly over the clip and play it to its end with
the deterministic policy (no scheduler, no switching, the training env's failure rules). It
prints, per skill: the share of starts that reach the clip's end, the mean time survived, and
the mean root-relative body position error while alive. Use it to find the skill that needs a
simpler motion or more training before reading Table I numbers.

    python benchmarks/skill_survival.py --policy policies/default/checkpoint.pt
    python benchmarks/skill_survival.py --zero-action      # PD + balance prior only
"""

from __future__ import annotations

import argparse
import itertools
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from switch_app.eval.runtime import env_cfg_from_checkpoint
from switch_app.motion.manifest import load_library
from switch_app.policy.policy import Policy
from switch_app.reference.frame import FrameTable
from switch_app.reference.players import TrajectoryPlayer, single_skill_trajectory
from switch_app.sim.env import TrackingEnv


def survival(lib_name: str, policy: Policy | None, config: dict | None, starts: int) -> dict:
    """Return {skill: {completed, survived_s, clip_s, mpbpe}} for K starts per skill."""
    lib = load_library(lib_name)
    table = FrameTable(lib)
    out = {}
    for s, clip in enumerate(lib.clips):
        n = int(table.skill_len[s])
        begin = np.linspace(0, max(n - 50, 0), starts).astype(int)  # leave >= 1 s to play
        trajs = [single_skill_trajectory(table, s, int(b)) for b in begin]
        it = itertools.cycle(trajs)  # the player and the env both reset all envs in order
        player = TrajectoryPlayer(table, lambda rng, it=it: next(it), starts)
        cfg = replace(env_cfg_from_checkpoint(config), num_envs=starts)
        env = TrackingEnv(cfg, player)
        obs = env.reset_all()
        alive = np.ones(starts, bool)
        steps = np.zeros(starts, int)
        errs = np.zeros(starts)
        fell = np.zeros(starts, bool)
        while alive.any():
            act = policy.act(obs) if policy is not None else np.zeros((starts, 29))
            obs, _, done, ex = env.step(act)
            errs += ex["errors"]["mpbpe"] * alive
            steps += alive
            fell |= alive & done & ~ex["time_outs"]
            alive &= ~done
        out[clip.name] = {
            "completed": float(1.0 - fell.mean()),
            "survived_s": float(steps.mean() * cfg.dt),
            "to_play_s": float((n - 1 - begin).mean() * cfg.dt),
            "mpbpe": float((errs / np.maximum(steps, 1)).mean()),
        }
        env.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, help="checkpoint.pt (omit with --zero-action)")
    ap.add_argument("--zero-action", action="store_true", help="PD + balance prior, no policy")
    ap.add_argument("--motions", default="builtin", help="library name or folder")
    ap.add_argument("--starts", type=int, default=16, help="start frames per skill")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if a.policy is None and not a.zero_action:
        ap.error("give --policy PATH or --zero-action")
    policy, config = None, None
    if a.policy is not None:
        import torch

        policy = Policy.load(a.policy)
        config = torch.load(a.policy, map_location="cpu", weights_only=True).get("config")
    res = survival(a.motions, policy, config, a.starts)
    if a.json:
        print(json.dumps(res, indent=2))
        return
    print(f"{'skill':<10} {'completed':>9} {'survived s':>10} {'to play s':>9} {'mpbpe m':>8}")
    for name, r in res.items():
        print(
            f"{name:<10} {100 * r['completed']:>8.0f}% {r['survived_s']:>10.2f}"
            f" {r['to_play_s']:>9.2f} {r['mpbpe']:>8.3f}"
        )


if __name__ == "__main__":
    main()
