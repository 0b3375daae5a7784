"""Squat hold: does a policy stay in lie_down's held squat, or drop onto its seat?

Starts the headless runtime exactly on chosen frames of a skill (default: lie_down's squat,
frames 60, 90 and 120, root at 0.38-0.40 m) and lets the policy and scheduler run for
``--seconds``. It prints, per start, the robot's and the reference's root height every
``--every`` ticks, and the mean action (in action-scale units, a residual on the reference's
joints) of the knees and ankle pitches over the first 0.2 s: session 14 read v29's as +0.6 to
+1.0 at the knees, pushing into the sit, where holding the squat needs the opposite sign.

    python benchmarks/squat_hold.py --policy policies/default/checkpoint.pt
    python benchmarks/squat_hold.py --policy runs/v42/checkpoint.pt --frames 100 140 --json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from switch_app.eval.runtime import Runtime, RuntimeCfg
from switch_app.motion.manifest import load_library
from switch_app.policy.policy import Policy

JOINTS = ("left_knee", "right_knee", "left_ankle_pitch", "right_ankle_pitch")
"""Joints whose mean action is printed."""
EARLY_S = 0.2
"""Window at the start over which the mean action is taken, s."""


def squat_hold(
    policy: Path, skill: str, frames: tuple[int, ...], seconds: float, every: int, motions: str
) -> list[dict]:
    """Return one record per start: root heights (robot, reference) and early mean actions."""
    lib = load_library(motions)
    rt = Runtime.from_checkpoint(policy, lib, RuntimeCfg())
    names = list(rt.env.robot_cfg.joint_names)
    idx = [names.index(f"{j}_joint") for j in JOINTS]
    ticks = int(round(seconds / rt.env.cfg.dt))
    early = max(1, int(round(EARLY_S / rt.env.cfg.dt)))
    out = []
    for f in frames:
        rt.start_at(skill, f)
        z, z_ref, acts = [], [], []
        for i in range(ticks):
            snap = rt.tick()
            if i < early:  # the action this tick applied, as the env recorded it
                acts.append(rt.env.action[0, idx].copy())
            if (i + 1) % every == 0:
                z.append(float(snap["qpos"][2]))
                z_ref.append(float(snap["ref_qpos"][2]))
        out.append(
            {
                "frame": f,
                "t": [round((k + 1) * every * rt.env.cfg.dt, 3) for k in range(len(z))],
                "root_z": z,
                "ref_root_z": z_ref,
                "early_action": dict(zip(JOINTS, np.mean(acts, 0).round(3).tolist(), strict=True)),
            }
        )
    rt.close()
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--policy", type=Path, required=True, help="checkpoint.pt")
    p.add_argument(
        "--motions", help="library to run on (default: the one the policy was trained on)"
    )
    p.add_argument("--skill", default="lie_down", help="skill to start in (default: lie_down)")
    p.add_argument("--frames", type=int, nargs="+", default=[60, 90, 120], help="start frames")
    p.add_argument("--seconds", type=float, default=0.8, help="time to run each start, s")
    p.add_argument("--every", type=int, default=4, help="ticks between printed heights")
    p.add_argument("--json", action="store_true", help="print the records as JSON")
    a = p.parse_args()
    motions = a.motions or Policy.load(a.policy).trained_motions()
    res = squat_hold(a.policy, a.skill, tuple(a.frames), a.seconds, a.every, motions)
    if a.json:
        print(json.dumps(res, indent=1))
        return
    print(f"{a.policy}: {a.skill}, root height robot/reference (m) every {res[0]['t'][0]} s")
    for r in res:
        pairs = zip(r["root_z"], r["ref_root_z"], strict=True)
        zs = " ".join(f"{z:.2f}/{zr:.2f}" for z, zr in pairs)
        act = " ".join(f"{k} {v:+.2f}" for k, v in r["early_action"].items())
        print(f"  frame {r['frame']:4d}: {zs}")
        print(f"  {'':10s}  mean action, first {EARLY_S} s: {act}")


if __name__ == "__main__":
    main()
