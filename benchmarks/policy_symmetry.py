"""Policy symmetry: how far a policy's actions are from the mirror image of its own.

The G1 and the built-in skills are left-right symmetric (dance sways both ways), so a policy
that tracks one side well and not the other is asymmetric, not short of data. For every skill,
K envs start at frames spread over the clip and play it for ``--seconds`` with the
deterministic policy; at every step the actor's mean action a(o) is compared with the mirror
of its action on the mirrored observation, M a(M o) (``switch_app.sim.symmetry``, the same
mirror as symmetry augmentation). It prints, per skill, the mean squared disagreement (rsl_rl's
``loss/symmetry``, which the training log shows when symmetry is on), the mean squared action
beside it for scale, their ratio, and the joints that disagree most. A symmetric policy has
disagreement 0; one whose mirrored action is unrelated to its own has about twice the mean
squared action.

    python benchmarks/policy_symmetry.py --policy policies/default/checkpoint.pt
    python benchmarks/policy_symmetry.py --policy ... --skills stand,dance --starts 8 --json
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from switch_app.eval.runtime import env_cfg_from_checkpoint
from switch_app.motion.manifest import load_library
from switch_app.policy.policy import Policy
from switch_app.reference.frame import FrameTable
from switch_app.reference.players import TrajectoryPlayer
from switch_app.sim.env import TrackingEnv
from switch_app.sim.symmetry import env_mirrors


def symmetry(
    lib_name: str,
    policy: Policy,
    config: dict | None,
    starts: int,
    seconds: float,
    skills: tuple[str, ...] = (),
) -> dict:
    """Return {skill: {disagreement, action_sq, ratio, by_group, worst_joints}}.

    Means over steps, envs and joints; ``by_group`` is the disagreement over the leg, waist
    and arm joints alone, ``worst_joints`` maps the three joints with the largest mean squared
    disagreement to it.
    Envs that fail keep being reset by the env, as in training; the figures are over every
    step played.
    """
    lib = load_library(lib_name)
    table = FrameTable(lib)
    out = {}
    for s, clip in enumerate(lib.clips):
        if skills and clip.name not in skills:
            continue
        last = max(int(table.skill_len[s]) - int(seconds * clip.fps) - 1, 0)
        begin = np.linspace(0, last, starts).astype(int)
        player = TrajectoryPlayer.from_starts(table, s, begin)  # env i starts on begin[i]
        cfg = replace(env_cfg_from_checkpoint(config), num_envs=starts, seed=0)
        env = TrackingEnv(cfg, player)
        mirror_obs, _ = env_mirrors(env)
        joint_names = env.robot_cfg.joint_names
        obs = env.reset_all()
        diff_sq = np.zeros(len(joint_names))
        act_sq = 0.0
        n = 0
        for _ in range(int(round(seconds / cfg.dt))):
            act = policy.act(obs)
            mirrored = env.mirror.joints(policy.act(mirror_obs(obs)))
            diff_sq += ((act - mirrored) ** 2).sum(0)
            act_sq += float((act**2).mean(1).sum())
            n += len(act)
            obs, *_ = env.step(act)
        env.close()
        per_joint = diff_sq / n
        worst = np.argsort(per_joint)[::-1][:3]
        dis, sq = float(per_joint.mean()), act_sq / n
        out[clip.name] = {
            "disagreement": dis,
            "action_sq": sq,
            "ratio": dis / sq if sq > 0 else float("nan"),
            "by_group": {
                g: float(per_joint[[i for i, j in enumerate(joint_names) if _group(j) == g]].mean())
                for g in ("legs", "waist", "arms")
            },
            "worst_joints": {joint_names[j]: float(per_joint[j]) for j in worst},
        }
    return out


def _group(joint: str) -> str:
    """Return the body group of a G1 joint name: legs, waist or arms."""
    if joint.startswith("waist"):
        return "waist"
    return "legs" if any(k in joint for k in ("hip", "knee", "ankle")) else "arms"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, required=True, help="checkpoint.pt")
    ap.add_argument(
        "--motions", help="library to run on (default: the one the policy was trained on)"
    )
    ap.add_argument("--starts", type=int, default=4, help="start frames per skill")
    ap.add_argument("--seconds", type=float, default=1.0, help="seconds played per start")
    ap.add_argument("--skills", default="", help="comma-separated skills (default: all)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    import torch

    policy = Policy.load(a.policy)
    config = torch.load(a.policy, map_location="cpu", weights_only=True).get("config")
    skills = tuple(x for x in a.skills.split(",") if x)
    res = symmetry(
        a.motions or policy.trained_motions(), policy, config, a.starts, a.seconds, skills
    )
    if a.json:
        print(json.dumps(res, indent=2))
        return
    head = (
        f"{'skill':<10} {'disagreement':>12} {'legs':>6} {'waist':>6} {'arms':>6} {'action^2':>9}"
    )
    print(f"{head} {'ratio':>6}  worst joints")
    for name, r in res.items():
        worst = ", ".join(f"{k} {v:.3g}" for k, v in r["worst_joints"].items())
        print(
            f"{name:<10} {r['disagreement']:>12.3g}"  # 3 significant digits: a symmetric
            + "".join(f" {r['by_group'][g]:>6.2g}" for g in ("legs", "waist", "arms"))
            + f" {r['action_sq']:>9.3f}"  # policy's figures are 1e-4, not 0.000
            f" {r['ratio']:>6.2g}  {worst}"
        )


if __name__ == "__main__":
    main()
