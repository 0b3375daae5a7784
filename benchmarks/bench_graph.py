"""Benchmark the skill graph: build, cache load, V*/NextHop, online entry + plan latency, memory.

Libraries: every ../shared/motions/lafan1_g1 CSV as one skill (30 fps resampled to 50 fps by
the motion importer, ~6.4e4 frames) and the built-in library. Online queries are random robot
states (a random frame's qpos with a random global yaw and x-y offset, joint noise 0.05 rad,
joint-velocity noise 0.5 rad/s) against a random skill's prefix; each is timed end to end:
FK features, entry top-k, planner (cached V* for Graph-Search), path segments. One core::

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/bench_graph.py [--json] [--queries 10000]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from switch_app import paths  # noqa: E402
from switch_app.graph import (  # noqa: E402
    GraphCfg,
    PlannerCfg,
    StateFeaturizer,
    build_graph,
    compute_values,
    graph_key,
    load_graph,
    make_entry_index,
    make_planner,
    save_graph,
    target_prefix,
)
from switch_app.graph.cache import cache_path  # noqa: E402
from switch_app.motion.kinematics import wxyz_to_xyzw, xyzw_to_wxyz  # noqa: E402
from switch_app.motion.library import MotionLibrary  # noqa: E402
from switch_app.robot import g1  # noqa: E402


def lafan_library(folder: Path) -> MotionLibrary:
    """Import every CSV in ``folder`` (30 fps) as one skill through the motion importer."""
    import warnings

    from switch_app.motion.io import JointLimitWarning, import_motion

    clips = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", JointLimitWarning)
        for f in sorted(folder.glob("*.csv")):
            clips.append(import_motion(f, fps=30.0).clip)
    return MotionLibrary(folder.name, tuple(clips))


def timed(fn, repeat: int = 1):
    """Return (result of the last call, best wall time in s)."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def random_states(library: MotionLibrary, rng: np.random.Generator, n: int):
    """Return (qpos (n, 36), qvel (n, 35)) near random library frames, random heading."""
    qpos_all = np.concatenate([c.qpos() for c in library.clips])
    jv_all = np.concatenate([c.joint_vel for c in library.clips])
    pick = rng.integers(0, len(qpos_all), n)
    qpos, jv = qpos_all[pick].copy(), jv_all[pick].copy()
    yaw = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi, (n, 1)))
    qpos[:, :3] = yaw.apply(qpos[:, :3]) + np.c_[rng.uniform(-5, 5, (n, 2)), np.zeros(n)]
    qpos[:, 3:7] = xyzw_to_wxyz((yaw * Rotation.from_quat(wxyz_to_xyzw(qpos[:, 3:7]))).as_quat())
    qpos[:, 7:] += rng.normal(0.0, 0.05, (n, 29))
    qvel = np.concatenate([np.zeros((n, 6)), jv + rng.normal(0.0, 0.5, (n, 29))], axis=1)
    return qpos, qvel


def query_latency(graph, library, planner_name: str, pcfg: PlannerCfg, n: int, seed: int = 0):
    """Time n online queries (featurize + top-k + plan); return percentiles and stage medians."""
    rng = np.random.default_rng(seed)
    qpos, qvel = random_states(library, rng, n)
    skills = rng.integers(0, graph.num_skills, n)
    targets = [target_prefix(graph, k, pcfg.target_fraction) for k in range(graph.num_skills)]
    featurize = StateFeaturizer(g1.load_model(copy=False), graph.cfg)
    index = make_entry_index(graph, pcfg)
    planner = make_planner(planner_name, pcfg)
    if planner_name == "graph":
        for t in targets:  # V* per target set is computed once and cached (not per query)
            planner.values(graph, t)
    planner.plan(graph, targets[0], None, index.query(graph.features[0], pcfg.top_k))  # warm
    total, stages, reached, segs = np.empty(n), np.empty((n, 3)), 0, 0
    for i in range(n):
        t0 = time.perf_counter()
        x = featurize(qpos[i], qvel[i])
        t1 = time.perf_counter()
        cand = index.query(x, pcfg.top_k)
        t2 = time.perf_counter()
        plan = planner.plan(graph, targets[skills[i]], x, cand)
        t3 = time.perf_counter()
        total[i], stages[i] = t3 - t0, (t1 - t0, t2 - t1, t3 - t2)
        reached += plan.path.reached
        segs += len(plan.path.segments)
    ms = 1e3
    return {
        "p50_ms": float(np.percentile(total, 50) * ms),
        "p99_ms": float(np.percentile(total, 99) * ms),
        "max_ms": float(total.max() * ms),
        "stage_p50_ms": dict(
            zip(
                ("features_fk", "entry_topk", "plan"),
                (np.median(stages, axis=0) * ms).tolist(),
                strict=True,
            )
        ),
        "reached_fraction": reached / n,
        "mean_segments": segs / n,
    }


def entry_recall(graph, library, pcfg: PlannerCfg, n: int = 500, seed: int = 1) -> dict:
    """Fraction of queries whose approximate nearest frame is the exact one; d ratio p99."""
    rng = np.random.default_rng(seed)
    qpos, qvel = random_states(library, rng, n)
    featurize = StateFeaturizer(g1.load_model(copy=False), graph.cfg)
    index = make_entry_index(graph, pcfg)
    hit, ratio = 0, []
    for i in range(n):
        x = featurize(qpos[i], qvel[i])
        a, e = index.query(x, 1), index.query(x, 1, exact=True)
        hit += int(a.nodes[0] == e.nodes[0])
        ratio.append(a.distance[0] / max(e.distance[0], 1e-12))
    return {"recall_at_1": hit / n, "distance_ratio_p99": float(np.percentile(ratio, 99))}


def memory_mb(graph, table, pcfg: PlannerCfg) -> dict:
    """Approximate resident sizes of the graph's parts in MB."""
    mb = 1 / 2**20
    csr = graph.reverse_cost_matrix
    index = make_entry_index(graph, pcfg)
    tree = getattr(index, "tree", None)
    return {
        "stored_arrays": graph.nbytes() * mb,
        "features": graph.features.nbytes * mb,
        "edge_table": sum(a.nbytes for a in graph.edges.values()) * mb,
        "cost_csr": (csr.data.nbytes + csr.indices.nbytes + csr.indptr.nbytes) * mb,
        "value_table_per_target": sum(a.nbytes for a in vars(table).values()) * mb,
        "entry_index_tree": 0.0 if tree is None else tree.data.nbytes * mb * 2,
    }


def bench_library(library, cfg: GraphCfg, pcfg: PlannerCfg, queries: int, cache_dir: Path):
    """Run every measurement on one library and return a dict of figures."""
    key, t_hash = timed(lambda: graph_key(library, cfg))
    graph, t_build = timed(lambda: build_graph(library, cfg, key=key))
    path = cache_path(library.name, key, cache_dir)
    _, t_save = timed(lambda: save_graph(graph, path))
    loaded, t_load = timed(lambda: load_graph(path, expected_key=key), repeat=3)
    _, t_derive = timed(lambda: (loaded.edges, loaded.reverse_cost_matrix, loaded.run_break))
    vt = []
    for k in range(graph.num_skills):
        t = target_prefix(loaded, k, pcfg.target_fraction)
        table, dt = timed(lambda t=t: compute_values(loaded, t))
        vt.append(dt)
    out = {
        "library": library.name,
        "skills": graph.num_skills,
        **graph.summary(),
        "build_cold_s": t_build,
        "library_hash_s": t_hash,
        "cache_save_s": t_save,
        "cache_load_s": t_load,
        "cache_file_mb": path.stat().st_size / 2**20,
        "derive_edges_csr_s": t_derive,
        "values_per_target_ms": {"mean": 1e3 * float(np.mean(vt)), "max": 1e3 * float(max(vt))},
        "memory_mb": memory_mb(loaded, table, pcfg),
        "entry_index": entry_recall(loaded, library, pcfg),
    }
    for name in ("graph", "nn"):
        out[f"query_{name}"] = query_latency(loaded, library, name, pcfg, queries)
    return out


def _print(r: dict) -> None:
    print(
        f"\n== {r['library']}: {r['skills']} skills, {r['frames']} frames, "
        f"{r['buffer_nodes']} buffer nodes, {r['edges']} edges "
        f"({r['consecutive_edges']} consecutive, {r['cross_skill_edges']} cross, "
        f"{r['cross_skill_edges_with_buffers']} with buffers)"
    )
    print(f"build (cold)        {r['build_cold_s']:9.3f} s")
    print(
        f"cache load          {r['cache_load_s']:9.3f} s  ({r['cache_file_mb']:.1f} MB file; "
        f"library hash {r['library_hash_s']:.3f} s, edges+CSR {r['derive_edges_csr_s']:.3f} s)"
    )
    v = r["values_per_target_ms"]
    print(f"V*/NextHop          {v['mean']:9.2f} ms per target set (max {v['max']:.2f})")
    for name in ("graph", "nn"):
        q = r[f"query_{name}"]
        st = ", ".join(f"{k} {v:.3f}" for k, v in q["stage_p50_ms"].items())
        print(
            f"query [{name:5s}]       p50 {q['p50_ms']:.3f} ms  p99 {q['p99_ms']:.3f} ms  "
            f"max {q['max_ms']:.2f} ms  (stage p50: {st}; reached {q['reached_fraction']:.3f})"
        )
    e = r["entry_index"]
    print(
        f"entry index         recall@1 {e['recall_at_1']:.3f}, "
        f"d ratio p99 {e['distance_ratio_p99']:.3f}"
    )
    m = r["memory_mb"]
    print("memory [MB]         " + ", ".join(f"{k} {v:.1f}" for k, v in m.items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON only")
    ap.add_argument("--queries", type=int, default=10_000, help="online queries per planner")
    ap.add_argument("--lafan", type=Path, default=paths.SHARED_MOTIONS_DIR / "lafan1_g1")
    ap.add_argument("--no-builtin", action="store_true", help="skip the built-in library")
    ap.add_argument("--no-lafan", action="store_true", help="skip the LAFAN1 library")
    args = ap.parse_args()
    cfg, pcfg = GraphCfg(), PlannerCfg()
    libs = []
    if not args.no_builtin:
        from switch_app.motion.builtin import build_builtin_library

        libs.append(build_builtin_library)
    if not args.no_lafan and args.lafan.is_dir():
        libs.append(lambda: lafan_library(args.lafan))
    results = []
    with tempfile.TemporaryDirectory(prefix="bench-graph-") as tmp:
        for make in libs:
            lib = make()
            results.append(bench_library(lib, cfg, pcfg, args.queries, Path(tmp)))
            if not args.json:
                _print(results[-1])
    if args.json:
        print(json.dumps({"cfg": json.loads(cfg.to_json()), "results": results}, indent=2))


if __name__ == "__main__":
    main()
