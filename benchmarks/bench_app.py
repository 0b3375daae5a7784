"""Web app timings: Runtime tick, rerun log per tick, one render frame, the live render-loop rate,
and the graph view's data (layout, colours, edge subsample) for a synthetic 100k-node graph.

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_app.py [--policy policies/default/checkpoint.pt]``
(no browser attached; a browser adds only its websocket traffic to this process).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from switch_app.app import graph_view as gv
from switch_app.app.logging import RerunCfg, RerunLogger
from switch_app.app.server import App, ServerCfg
from switch_app.app.session import Session
from switch_app.eval.runtime import Runtime, SwitchSkill
from switch_app.motion.manifest import BUILTIN, load_library
from switch_app.policy.policy import Policy


def ms_per_call(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e3


def graph_view_s(num_frames: int = 100_000, num_edges: int = 40_000) -> tuple[int, float]:
    """Nodes and seconds for the graph panel's data on a random 8-skill graph of that size."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from conftest import make_large_graph  # the graph tests/app's scale test checks

    g = make_large_graph(num_frames, num_edges)
    t0 = time.perf_counter()
    layout = gv.node_layout(g)
    gv.node_colours(g)
    gv.edge_segments(g, layout, gv.edge_subsample(g, 1500))
    return g.num_nodes, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--policy", type=Path, default=None)
    ap.add_argument(
        "--motions", help="library to run on (default: the one the policy was trained on)"
    )
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    trained = Policy.load(args.policy).trained_motions() if args.policy else BUILTIN
    lib = load_library(args.motions or trained)
    rt = Runtime.from_checkpoint(args.policy, lib) if args.policy else Runtime(lib)
    session = Session(rt)
    tick = ms_per_call(session.tick, 200)
    with tempfile.TemporaryDirectory() as tmp:
        logger = RerunLogger(RerunCfg(path=Path(tmp) / "bench.rrd"))
        snap = session.snapshot()
        log = ms_per_call(lambda: logger.log(snap), 500)
        logger.close()
    app = App(session, ServerCfg(port=0))
    render = ms_per_call(app.render_once, 100)
    session.submit(SwitchSkill("walk"))
    app.start()
    time.sleep(args.seconds)
    hz, ticks = app.stats["render_hz"], session.ticks
    app.stop()
    print(f"policy            {args.policy or 'none (PD + prior)'}")
    print(f"runtime tick      {tick:6.2f} ms (session.tick, incl. bookkeeping)")
    print(f"rerun log         {log:6.3f} ms per tick (file sink)")
    print(f"render frame      {render:6.2f} ms (robot + ghost + graph + panels, one atomic batch)")
    print(f"render loop       {hz:6.1f} Hz while the session ticks in real time")
    print(f"session           {ticks} ticks in total")
    nodes, secs = graph_view_s()
    print(
        f"graph view        {secs * 1e3:6.1f} ms for {nodes:,} nodes (layout, colours, 1,500 edges)"
    )


if __name__ == "__main__":
    main()
