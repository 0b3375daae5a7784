"""Learning check (issue 4): from scratch, can a policy track built-in stand and walk for 10 s?

Trains the `switch` preset on a library of just `stand` and `walk` for a step budget, then
runs the policy live through the scheduler: 2 s of stand, then walk is commanded, 10 s in
all, several trials. Passes when no trial falls or e-stops and the root-relative body
position error (E_mpbpe) stays under 0.1 m on average. Prints the figures; --json for
scripts. This is a benchmark, not a test: it takes tens of minutes on a 2-core machine.

    OMP_NUM_THREADS=1 python benchmarks/learning_check.py --steps 25000000 --out runs/lc
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from switch_app.eval.runtime import Runtime, SwitchSkill
from switch_app.motion.builtin import builtin_library
from switch_app.motion.library import MotionLibrary


def train(
    lib: MotionLibrary,
    steps: int,
    out: Path,
    resume: bool,
    nthread: int,
    symmetry: bool,
    stop_at: int | None = None,
) -> Path:
    """Train the ``switch`` preset with `switch train`'s defaults (the default policy's recipe)."""
    import signal

    from switch_app.graph import load_or_build
    from switch_app.train import PRESETS, Runner, edges_from_graph

    graph, _, _ = load_or_build(lib)
    cfg = PRESETS["switch"]()
    cfg = replace(
        cfg,
        total_steps=steps,
        env=replace(cfg.env, nthread=nthread),
        ppo=replace(cfg.ppo, symmetry_augmentation=symmetry),
    )
    runner = Runner(cfg, lib, edges_from_graph(graph), out, graph.key)
    if resume and (out / "train_state.pt").exists():
        runner.load(out / "train_state.pt")
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # kill saves, as Ctrl-C does
    try:
        runner.learn(stop_at)
    finally:
        runner.close()
    return out / "checkpoint.pt"


def evaluate(ckpt: Path, lib: MotionLibrary, trials: int) -> dict:
    rt = Runtime.from_checkpoint(ckpt, lib)
    results = []
    for k in range(trials):
        rt.start_at("stand", 5 * k)
        errs, bad = [], False
        for i in range(500):  # 10 s at 50 Hz
            if i == 100:
                rt.submit(SwitchSkill("walk"))
            s = rt.tick()
            errs.append(s["errors"].get("mpbpe", np.nan))
            bad |= s["scheduler"]["damping"] or any(e["type"] == "estop" for e in s["events"])
        results.append({"fell_or_estop": bool(bad), "mpbpe": float(np.nanmean(errs))})
    rt.close()
    mean_err = float(np.mean([r["mpbpe"] for r in results]))
    ok = not any(r["fell_or_estop"] for r in results) and mean_err < 0.1
    return {"passed": ok, "mean_mpbpe": mean_err, "trials": results}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=25_000_000, help="env-step budget")
    ap.add_argument("--out", type=Path, default=Path("runs/learning_check"))
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--nthread", type=int, default=1, help="rollout threads")
    ap.add_argument("--symmetry", action="store_true", help="left-right symmetry augmentation")
    ap.add_argument(
        "--stop-at", type=int, help="pause after this many env steps (resume later: --resume)"
    )
    ap.add_argument("--eval-only", action="store_true", help="skip training, evaluate --out")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    full = builtin_library()
    lib = MotionLibrary("stand_walk", (full["stand"], full["walk"]))
    t0 = time.time()
    ckpt = (
        a.out / "checkpoint.pt"
        if a.eval_only
        else train(lib, a.steps, a.out, a.resume, a.nthread, a.symmetry, a.stop_at)
    )
    train_min = (time.time() - t0) / 60
    import torch

    trained = int(torch.load(ckpt, map_location="cpu", weights_only=True).get("env_steps", 0))
    res = {
        "budget_steps": a.steps,
        "trained_steps": trained,
        "train_minutes_this_call": train_min,
        **evaluate(ckpt, lib, a.trials),
    }
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        print(
            f"trained {trained:,} of a {a.steps:,}-step schedule"
            f" ({train_min:.1f} min of training in this call)"
        )
        print(f"passed: {res['passed']}   mean E_mpbpe {res['mean_mpbpe']:.3f} m")
        for i, r in enumerate(res["trials"]):
            print(f"  trial {i}: fell/e-stop {r['fell_or_estop']}, E_mpbpe {r['mpbpe']:.3f} m")


if __name__ == "__main__":
    main()
