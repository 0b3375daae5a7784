"""Per-tick time of scheduler + policy + physics on one core, and the real-time factor.

    OMP_NUM_THREADS=1 python benchmarks/bench_runtime.py [--policy CKPT] [--onnx] [--json]

Runs the live runtime (one G1, online scheduler, policy) for --ticks control steps with a
scripted sequence of skill commands, and reports p50/p99 of the whole tick, of the policy
inference alone, and the real-time factor (50 Hz ticks per wall second / 50).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from switch_app.eval.runtime import Runtime, RuntimeCfg, SwitchSkill
from switch_app.motion.manifest import BUILTIN, load_library
from switch_app.policy.policy import Policy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, default=Path("policies/default/checkpoint.pt"))
    ap.add_argument(
        "--motions", help="library to run on (default: the one the policy was trained on)"
    )
    ap.add_argument("--onnx", action="store_true", help="run the policy with ONNX Runtime")
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(1)
    policy = a.policy if a.policy.exists() else None
    lib = load_library(a.motions or (Policy.load(policy).trained_motions() if policy else BUILTIN))
    cfg = RuntimeCfg(use_onnx=a.onnx)
    rt = Runtime.from_checkpoint(policy, lib, cfg) if policy else Runtime(lib)
    skills = ("walk", "kick", "dance", "stand", "kungfu")
    tick, pol = [], []
    t0 = time.perf_counter()
    for i in range(a.ticks):
        if i % 200 == 100:
            rt.submit(SwitchSkill(skills[(i // 200) % len(skills)]))
        s = time.perf_counter()
        snap = rt.tick()
        tick.append((time.perf_counter() - s) * 1e3)
        pol.append(snap["timing"]["policy_ms"])
    wall = time.perf_counter() - t0
    res = {
        "policy": str(a.policy) if a.policy.exists() else None,
        "onnx": a.onnx,
        "ticks": a.ticks,
        "tick_ms_p50": float(np.percentile(tick, 50)),
        "tick_ms_p99": float(np.percentile(tick, 99)),
        "policy_ms_p50": float(np.percentile(pol, 50)),
        "policy_ms_p99": float(np.percentile(pol, 99)),
        "real_time_factor": a.ticks * rt.env.cfg.dt / wall,
    }
    rt.close()
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in res.items():
            print(f"{k:>18}: {v:.3f}" if isinstance(v, float) else f"{k:>18}: {v}")


if __name__ == "__main__":
    main()
