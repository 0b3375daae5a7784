"""Benchmark the online scheduler: observe() + step() latency over scripted ticks, one core.

The built-in library's graph (built in memory, no cache file) drives 1,000 ticks at 50 Hz per
planner: the robot follows the reference with joint noise (0.01 rad, 0.05 rad/s), a new skill
is commanded every 100 ticks, and at tick 500 the robot "falls" (lies still in lie_down's last
pose) until the scheduler has e-stopped and planned its recovery. Reported: per-tick
observe()+step() wall time (p50 / p99 / max), the same on ticks that planned, the planner's
own latency from the events, and current() (the runtime reads it every tick)::

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/bench_scheduler.py [--json] [--ticks 1000]
    python benchmarks/bench_scheduler.py --thresholds   # the distances behind A and B
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial.distance import cdist  # noqa: E402

from switch_app.graph import GraphCfg, StateFeaturizer, build_graph  # noqa: E402
from switch_app.motion.builtin import builtin_library  # noqa: E402
from switch_app.reference.frame import FrameTable, ReferenceFrame, apply_planar  # noqa: E402
from switch_app.robot import g1  # noqa: E402
from switch_app.scheduler import OnlineScheduler, SchedulerCfg  # noqa: E402

COMMANDS = ("kick", "walk", "dance", "kungfu", "stand", "walk", "kick", "dance", "stand", "walk")


def state_of(ref: ReferenceFrame) -> tuple[np.ndarray, np.ndarray]:
    """Return (qpos (36,), qvel (35,)) of a robot exactly on a (1,) reference."""
    qpos = np.concatenate([ref.root_pos_w[0], ref.root_quat_w[0], ref.joint_pos[0]])
    qvel = np.concatenate([ref.body_lin_vel_w[0, 0], ref.body_ang_vel_w[0, 0], ref.joint_vel[0]])
    return qpos.astype(np.float64), qvel.astype(np.float64)


def pct(a) -> dict[str, float]:
    """Return p50 / p90 / p99 / max / mean / n of a sample (same units)."""
    a = np.asarray(a, np.float64).ravel()
    if not len(a):
        return {}
    p50, p90, p99 = (float(v) for v in np.percentile(a, [50, 90, 99]))
    return {
        "p50": p50,
        "p90": p90,
        "p99": p99,
        "max": float(a.max()),
        "mean": float(a.mean()),
        "n": len(a),
    }


def run_script(sched: OnlineScheduler, lying, ticks: int, seed: int = 0) -> dict:
    """Drive ``ticks`` scripted ticks; return latency samples (ms) and event counts."""
    rng = np.random.default_rng(seed)
    tick_ms, plan_tick_ms, cur_ms, events = [], [], [], []
    fallen_until = -1
    for k in range(ticks):
        if k % 100 == 50:
            sched.command(COMMANDS[(k // 100) % len(COMMANDS)])
        if k == ticks // 2:
            fallen_until = k + 200
        if k < fallen_until and sched.mode not in ("recovering", "buffer"):
            qpos, qvel = lying  # fallen: until the recovery path is installed
        else:
            qpos, qvel = state_of(sched.current())
            qpos[7:] += rng.normal(0.0, 0.01, 29)
            qvel[6:] += rng.normal(0.0, 0.05, 29)
        t0 = time.perf_counter()
        sched.observe(qpos, qvel, 0.02 * k)
        sched.step()
        t1 = time.perf_counter()
        sched.current()
        cur_ms.append(1e3 * (time.perf_counter() - t1))
        new = sched.drain_events()
        (plan_tick_ms if any(e["type"] == "path_installed" for e in new) else tick_ms).append(
            1e3 * (t1 - t0)
        )
        events += new
    plans = [e["latency_ms"] for e in events if e["type"] == "path_installed"]
    kinds = [e["type"] for e in events]
    return {
        "tick_ms": pct(tick_ms + plan_tick_ms),
        "tick_without_plan_ms": pct(tick_ms),
        "tick_with_plan_ms": pct(plan_tick_ms),
        "planner_latency_ms": pct(plans),
        "current_ms": pct(cur_ms),
        "events": {k: kinds.count(k) for k in sorted(set(kinds))},
    }


def thresholds(graph, library) -> dict:
    """Return the feature-distance statistics the defaults of A and B are set from."""
    f, off = graph.features.astype(np.float64), graph.skill_offsets
    consec = np.concatenate(
        [np.abs(np.diff(f[off[k] : off[k + 1]], axis=0)).sum(1) for k in range(graph.num_skills)]
    )
    lag5 = np.concatenate(
        [np.abs(f[off[k] + 5 : off[k + 1]] - f[off[k] : off[k + 1] - 5]).sum(1) for k in range(7)]
    )
    d = cdist(f, f, "cityblock")
    other = np.where(graph.frame_skill[:, None] == graph.frame_skill[None], np.inf, d).min(1)
    h = np.concatenate([c.root_pos_w[:, 2] for c in library.clips])
    lying_vs_standing = d[np.ix_(h < 0.2, h > 0.65)]
    rng = np.random.default_rng(0)
    noise = {}
    for sq, sv in ((0.02, 0.2), (0.05, 0.5)):
        e = np.abs(rng.normal(0, sq, (4000, 29))).sum(1) + np.abs(
            rng.normal(0, sv, (4000, 29))
        ).sum(1)
        noise[f"q{sq}_qd{sv}"] = pct(e)
    return {
        "consecutive_frames": pct(consec),
        "frames_5_apart": pct(lag5),
        "nearest_other_skill": pct(other),
        "graph_hops": pct(graph.trans_distance),
        "lying_vs_standing": {"min": float(lying_vs_standing.min()), **pct(lying_vs_standing)},
        "joint_noise": noise,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=1000)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--thresholds", action="store_true", help="print the A / B statistics")
    args = ap.parse_args()
    t0 = time.perf_counter()
    library = builtin_library()
    graph = build_graph(library, GraphCfg())
    table = FrameTable(library)
    feat = StateFeaturizer(g1.load_model(), graph.cfg)
    out: dict = {"setup_s": time.perf_counter() - t0, "graph_summary": graph.summary()}
    if args.thresholds:
        out["thresholds"] = thresholds(graph, library)
    else:
        ref = table.gather(np.array([graph.frame_node("lie_down", 475)]))
        qpos, qvel = state_of(apply_planar(ref, np.array([0.5]), np.array([[1.0, 2.0]])))
        lying = (qpos, np.zeros_like(qvel))
        for planner in ("graph", "nn"):
            sched = OnlineScheduler(graph, table, feat, SchedulerCfg(planner=planner))
            out[planner] = run_script(sched, lying, args.ticks)
    if args.json:
        print(json.dumps(out, default=float))
        return
    for name, res in out.items():
        if not isinstance(res, dict) or name == "graph_summary":
            print(f"{name}: {res}")
            continue
        print(f"== {name}")
        for key, val in res.items():
            if key == "joint_noise":
                val = {k: round(v["p50"], 2) for k, v in val.items()}
            fmt = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in val.items()}
            print(f"  {key:22s} {fmt}")


if __name__ == "__main__":
    main()
