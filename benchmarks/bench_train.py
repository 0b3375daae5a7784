"""Benchmark end-to-end training throughput against the raw MuJoCo bound (layer: benchmarks).

Env steps per second of the whole loop (rollout + PPO update) of the ``switch`` preset, and
its ratio to the raw bound measured in the same run::

    bound = cores / (decimation * mean mj_step time)

with the mj_step time taken on one MjData of the env model standing at the ``home`` keyframe
and ``cores`` = the rollout threads (``--nthread``). The rest of the time is split into the
C rollout (``mujoco.rollout``), numpy obs/reward/reset work, the torch adapter, policy
inference (``PPO.act``), PPO bookkeeping and the PPO update.

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/bench_train.py --iterations 5 [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import mujoco
import torch

from switch_app.reference.frame import FrameTable
from switch_app.train.config import PRESETS
from switch_app.train.runner import Runner
from switch_app.train.sampling import nearest_pose_edges


def library(name: str):
    if name == "builtin":
        from switch_app.motion.builtin import build_builtin_library

        return build_builtin_library()
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from conftest import make_synthetic_clip

    from switch_app.motion.library import MotionLibrary

    return MotionLibrary("synthetic", tuple(make_synthetic_clip(f"s{k}", 300, k) for k in range(3)))


def mj_step_time(model: mujoco.MjModel, steps: int = 2000) -> float:
    """Mean mj_step wall time (s) on one MjData standing at the home keyframe."""
    d = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    mujoco.mj_resetDataKeyframe(model, d, key)
    for _ in range(100):
        mujoco.mj_step(model, d)
    total = 0.0
    for k in range(steps):
        if k % 200 == 0:
            mujoco.mj_resetDataKeyframe(model, d, key)
        t = time.perf_counter()
        mujoco.mj_step(model, d)
        total += time.perf_counter() - t
    return total / steps


class Timer:
    """Wrap a bound method and add up its wall time."""

    def __init__(self, obj, name: str):
        self.total, self.fn = 0.0, getattr(obj, name)
        setattr(obj, name, self)

    def __call__(self, *a, **kw):
        t = time.perf_counter()
        try:
            return self.fn(*a, **kw)
        finally:
            self.total += time.perf_counter() - t


def run(args) -> dict:
    torch.set_num_threads(1)
    lib = library(args.motions)
    cfg = PRESETS["switch"]()
    cfg = replace(
        cfg,
        env=replace(cfg.env, num_envs=args.num_envs, nthread=args.nthread),
        progress_bar=False,
        plot_every=10**9,
        total_steps=10**9,
        checkpoint_every_s=1e9,
    )
    batch = args.num_envs * cfg.ppo.num_steps_per_env
    with tempfile.TemporaryDirectory() as out:
        runner = Runner(cfg, lib, nearest_pose_edges(FrameTable(lib)), Path(out))
        tracking = runner.env.env
        step_before = mj_step_time(tracking.model)
        runner.cfg = replace(runner.cfg, total_steps=batch)  # warm-up iteration
        runner.learn()
        rollout_t = Timer(tracking._rollout, "rollout")
        env_t = Timer(tracking, "step")
        save_t = Timer(runner, "save")  # the final checkpoint + curve: one-off, not throughput
        runner.history.clear()
        runner.cfg = replace(runner.cfg, total_steps=batch * (1 + args.iterations))
        start = time.perf_counter()
        runner.learn()
        wall = time.perf_counter() - start - save_t.total
        # The CPUs are shared: time mj_step before and after the loop and use the mean.
        step_s = 0.5 * (step_before + mj_step_time(tracking.model))
        runner.close()
    timers = {"rollout": rollout_t.total, "env_step": env_t.total, "save": save_t.total}
    r = breakdown(runner.history, batch, wall, timers)
    bound = args.nthread / (tracking.cfg.decimation * step_s)
    return {
        "motions": lib.name,
        "num_envs": args.num_envs,
        "nthread": args.nthread,
        "cpu_count": os.cpu_count(),
        "decimation": tracking.cfg.decimation,
        "iterations": args.iterations,
        "mj_step_us": step_s * 1e6,
        "mj_step_us_before": step_before * 1e6,
        "raw_bound_steps_per_s": bound,
        "ratio_to_bound": r["steps_per_s"] / bound,
        **r,
    }


def breakdown(rows: list[dict], batch: int, wall: float, timers: dict[str, float]) -> dict:
    """Split the loop's wall time into rollout C, numpy, adapter, inference, PPO and logging."""
    steps = len(rows) * batch
    collect = sum(r["collect_s"] for r in rows)
    update = sum(r["update_s"] for r in rows)
    act = sum(r["act_s"] for r in rows)
    adapter_env = sum(r["env_s"] for r in rows)
    split = {
        "rollout_c_s": timers["rollout"],
        "numpy_obs_reward_reset_s": timers["env_step"] - timers["rollout"],
        "torch_adapter_s": adapter_env - timers["env_step"],
        "policy_inference_s": act,
        "ppo_bookkeeping_s": collect - act - adapter_env,
        "ppo_update_s": update,
        "logging_s": wall - collect - update,
    }
    return {
        "env_steps": steps,
        "wall_s": wall,
        "steps_per_s": steps / wall,
        "collect_only_steps_per_s": steps / collect,
        "final_save_s": timers["save"],
        "split_s": split,
        "split_share": {k: v / wall for k, v in split.items()},
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--motions", default="synthetic", choices=("synthetic", "builtin"))
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--nthread", type=int, default=1)
    p.add_argument("--iterations", type=int, default=5)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    r = run(args)
    if args.json:
        print(json.dumps(r, indent=2))
        return
    print(
        f"{r['motions']}: {r['num_envs']} envs, {r['nthread']} rollout thread(s) "
        f"({r['cpu_count']} CPUs), decimation {r['decimation']}"
    )
    print(f"mj_step {r['mj_step_us']:.1f} us -> raw bound {r['raw_bound_steps_per_s']:.0f} steps/s")
    print(
        f"end to end {r['steps_per_s']:.0f} steps/s = {100 * r['ratio_to_bound']:.1f}% of bound "
        f"(collection only {r['collect_only_steps_per_s']:.0f} steps/s)"
    )
    for k, v in r["split_s"].items():
        print(f"  {k:26s} {v:7.2f} s  {100 * r['split_share'][k]:5.1f}%")


if __name__ == "__main__":
    main()
