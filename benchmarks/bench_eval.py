"""Benchmark the evaluation runner: Runtime build, trial ticks/s, recording and metric cost.

Runs a few easy-level trials of the zero-residual controller (no policy) on the built-in
library in this process and reports the wall time per control tick with and without the
recorder, so the eval overhead on top of the Runtime is visible. One core::

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/bench_eval.py [--json] [--trials 3]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

from switch_app.eval.levels import make_plans  # noqa: E402
from switch_app.eval.trials import PolicySpec, TrialCfg, TrialTask, get_runtime, run_task  # noqa: E402
from switch_app.motion.manifest import load_library  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    spec = PolicySpec("none", None)
    t0 = time.perf_counter()
    rt = get_runtime(spec, "scheduler")
    build_s = time.perf_counter() - t0
    rt.start_at("stand", 0)
    t0 = time.perf_counter()
    for _ in range(200):
        rt.tick()
    bare_ms = (time.perf_counter() - t0) / 200 * 1e3
    lengths = {c.name: c.num_frames for c in load_library("builtin").clips}
    plans = make_plans(("easy",), args.trials, 0, lengths)
    cfg = TrialCfg(timeout_s=4.0, hold_s=1.0, stop_on_failure=False)
    ticks, t0 = 0, time.perf_counter()
    for p in plans:
        ticks += round(run_task(TrialTask(spec, p, cfg)).duration / rt.env.cfg.dt)
    trial_ms = (time.perf_counter() - t0) / max(ticks, 1) * 1e3
    out = {
        "runtime_build_s": round(build_s, 2),
        "tick_ms_bare": round(bare_ms, 3),
        "tick_ms_in_trial": round(trial_ms, 3),
        "ticks": ticks,
        "sim_speed_x_realtime": round(rt.env.cfg.dt * 1e3 / trial_ms, 1),
    }
    print(json.dumps(out) if args.json else "\n".join(f"{k:>22}: {v}" for k, v in out.items()))


if __name__ == "__main__":
    main()
