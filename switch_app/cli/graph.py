"""``switch graph``: build (or load) a library's skill graph, plan on it, plot it (layer: cli).

Examples::

    switch graph build --motions builtin
    switch graph plan --motions builtin --from walk:120 --to kick --planner nn --json
    switch graph plot --motions builtin --from walk:120 --to kick --out graph.png
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro

from switch_app import paths
from switch_app.graph import (
    Candidates,
    GraphCfg,
    Plan,
    PlannerCfg,
    SkillGraph,
    load_or_build,
    make_entry_index,
    make_planner,
    target_prefix,
)
from switch_app.motion.clip import MotionError
from switch_app.motion.library import MotionLibrary

Motions = Annotated[str, tyro.conf.arg(metavar="LIB")]
From = Annotated[str, tyro.conf.arg(name="from", metavar="SKILL:FRAME")]


@dataclass(frozen=True)
class BuildConfig:
    """Build a library's skill graph (or load it from graph_cache/) and print its size."""

    motions: Motions = "builtin"
    """'builtin' (or 'builtin-roll', with roll_over), a library folder or a library.toml file."""
    graph: GraphCfg = GraphCfg()
    """Graph construction settings (part of the cache key)."""
    cache_dir: Path = paths.GRAPH_CACHE_DIR
    """Folder of cached graphs."""
    rebuild: bool = False
    """Build even if a valid cached graph exists."""
    json: bool = False
    """Print JSON instead of text."""


@dataclass(frozen=True)
class PlanConfig:
    """Plan from a skill frame to a commanded skill and print the path's segments and hops."""

    from_: From
    """Start state: the frame FRAME of skill SKILL (the robot is assumed to be there)."""
    to: str
    """Commanded skill; the target set is its first --planner-cfg.target-fraction of frames."""
    motions: Motions = "builtin"
    """'builtin' (or 'builtin-roll', with roll_over), a library folder or a library.toml file."""
    planner: Literal["graph", "nn"] = "graph"
    """Planner: global Graph-Search or local Nearest-Neighbour."""
    planner_cfg: PlannerCfg = PlannerCfg()
    """Planner and entry-selection settings."""
    entry_search: bool = True
    """Choose the entry among the top-k frames nearest to the start, as the scheduler does;
    --no-entry-search plans from the start frame itself."""
    graph: GraphCfg = GraphCfg()
    """Graph construction settings (part of the cache key)."""
    cache_dir: Path = paths.GRAPH_CACHE_DIR
    """Folder of cached graphs."""
    json: bool = False
    """Print JSON instead of text."""


@dataclass(frozen=True)
class PlotConfig:
    """Save a picture of the graph (skills over time, cross-skill edges, optional planned path)."""

    out: Path
    """PNG file to write."""
    motions: Motions = "builtin"
    """'builtin' (or 'builtin-roll', with roll_over), a library folder or a library.toml file."""
    from_: Annotated[str | None, tyro.conf.arg(name="from", metavar="SKILL:FRAME")] = None
    """Start of a path to highlight (needs --to)."""
    to: str | None = None
    """Commanded skill of the highlighted path."""
    planner: Literal["graph", "nn"] = "graph"
    """Planner of the highlighted path."""
    planner_cfg: PlannerCfg = PlannerCfg()
    """Planner and entry-selection settings."""
    graph: GraphCfg = GraphCfg()
    """Graph construction settings (part of the cache key)."""
    cache_dir: Path = paths.GRAPH_CACHE_DIR
    """Folder of cached graphs."""
    max_edges: int = 3000
    """Cross-skill edges drawn at most (a random subset)."""


def load_motion_library(spec: str) -> MotionLibrary:
    """Resolve LIB ('builtin' or a folder / manifest) through the motion layer."""
    from switch_app.motion.manifest import load_library

    return load_library(spec)


def _graph(motions: str, cfg: GraphCfg, cache_dir: Path, rebuild: bool = False):
    """Return (graph, cache path, hit, seconds) for a library spec."""
    library = load_motion_library(motions)
    t0 = time.perf_counter()
    graph, path, hit = load_or_build(library, cfg, cache_dir, rebuild=rebuild)
    return graph, path, hit, time.perf_counter() - t0


def run_build(cfg: BuildConfig) -> dict[str, Any]:
    """Build or load the graph, print its summary and return it."""
    graph, path, hit, seconds = _graph(cfg.motions, cfg.graph, cfg.cache_dir, cfg.rebuild)
    out = {
        **graph.summary(),
        "library": graph.library_name,
        "key": graph.key,
        "cache_path": str(path),
        "cache_hit": hit,
        "seconds": round(seconds, 4),
    }
    if cfg.json:
        print(json.dumps(out, indent=2))
    else:
        verb = "loaded from cache" if hit else "built"
        print(
            f"skill graph '{graph.library_name}' {verb} in {seconds:.3f} s: "
            f"{out['nodes']} nodes ({out['frames']} frames + {out['buffer_nodes']} buffer nodes), "
            f"{out['edges']} edges ({out['consecutive_edges']} consecutive, "
            f"{out['cross_skill_edges']} cross-skill, "
            f"{out['cross_skill_edges_with_buffers']} of them with buffers)\n"
            f"cache: {path}"
        )
    return out


def parse_frame(graph: SkillGraph, text: str) -> int:
    """Return the node of 'SKILL:FRAME' (FRAME may be negative, counted from the end)."""
    skill, sep, frame = text.rpartition(":")
    if not sep or not skill:
        raise MotionError(f"--from: expected SKILL:FRAME, got {text!r}")
    try:
        k, f = graph.skill_index(skill), int(frame)
    except (KeyError, ValueError) as e:
        raise MotionError(f"--from {text!r}: {e}") from None
    n = graph.skill_length(k)
    if not -n <= f < n:
        raise MotionError(f"--from {text!r}: skill '{skill}' has frames 0..{n - 1}")
    return graph.frame_node(k, f % n)


def plan_from_frame(
    graph: SkillGraph,
    start: str,
    to: str,
    planner: str,
    pcfg: PlannerCfg,
    entry_search: bool = True,
) -> Plan:
    """Plan from a frame (its features as the robot state) to skill ``to``."""
    node = parse_frame(graph, start)
    if to not in graph.skill_names:
        raise MotionError(f"--to: graph has no skill '{to}' (has {', '.join(graph.skill_names)})")
    x = graph.features[node]
    if entry_search:
        index = make_entry_index(graph, pcfg)
        candidates = index.query(x, pcfg.top_k)
    else:
        candidates = Candidates.single(node)
    target = target_prefix(graph, to, pcfg.target_fraction)
    return make_planner(planner, pcfg).plan(graph, target, x, candidates)


def _frame_name(graph: SkillGraph, node: int) -> str:
    return f"{graph.skill_names[graph.frame_skill[node]]}:{graph.frame_index[node]}"


def describe_plan(graph: SkillGraph, plan: Plan) -> dict[str, Any]:
    """Return a JSON-ready description: segments with frame ranges, hops, costs."""
    segs = []
    for s in plan.path.segments:
        if s.kind == "skill":
            f0, f1 = graph.frame_index[s.first_node], graph.frame_index[s.last_node]
            skill = graph.skill_names[graph.frame_skill[s.first_node]]
            segs.append({"skill": skill, "frames": [int(f0), int(f1)]})
        else:
            target = int(graph.buffer_target[s.first_node - graph.num_frames])
            segs.append({"buffer": s.length, "to": _frame_name(graph, target)})
    hops = [
        {
            "from": _frame_name(graph, int(graph.trans_src[t])),
            "to": _frame_name(graph, int(graph.trans_dst[t])),
            "distance": round(float(graph.trans_distance[t]), 4),
            "buffers": int(graph.trans_num_buffers[t]),
            "height_gap": round(float(graph.trans_height_gap[t]), 4),
            "vz_gap": round(float(graph.trans_vz_gap[t]), 4),
            "cost": round(float(graph.trans_cost[t]), 4),
        }
        for t in plan.path.transitions
    ]
    cost = plan.path.cost
    return {
        "entry": _frame_name(graph, plan.entry),
        "reached": plan.path.reached,
        "truncated": plan.path.truncated,
        "segments": segs,
        "hops": hops,
        "steps": int(sum(s.length for s in plan.path.segments)),
        "total_cost": round(cost, 4) if math.isfinite(cost) else None,
    }


def _format_plan(desc: dict[str, Any]) -> str:
    lines = [
        f"entry {desc['entry']}; reached target: {desc['reached']}; "
        f"total cost {desc['total_cost']}; {desc['steps']} steps"
    ]
    for s in desc["segments"]:
        if "skill" in s:
            lines.append(f"  {s['skill']:<16} frames {s['frames'][0]}..{s['frames'][1]}")
        else:
            lines.append(f"  {'(buffer)':<16} {s['buffer']} nodes toward {s['to']}")
    for h in desc["hops"]:
        lines.append(
            f"  hop {h['from']} -> {h['to']}: d = {h['distance']:.3f}, "
            f"{h['buffers']} buffers, root gap {100 * h['height_gap']:.1f} cm / "
            f"{h['vz_gap']:.2f} m/s, cost {h['cost']:.3f}"
        )
    return "\n".join(lines)


def run_plan(cfg: PlanConfig) -> dict[str, Any]:
    """Plan on the (cached) graph and print the path; return its description."""
    graph, _, _, _ = _graph(cfg.motions, cfg.graph, cfg.cache_dir)
    plan = plan_from_frame(graph, cfg.from_, cfg.to, cfg.planner, cfg.planner_cfg, cfg.entry_search)
    desc = {"planner": cfg.planner, "from": cfg.from_, "to": cfg.to, **describe_plan(graph, plan)}
    print(json.dumps(desc, indent=2) if cfg.json else _format_plan(desc))
    return desc


def run_plot(cfg: PlotConfig) -> Path:
    """Draw the graph (and a planned path when --from and --to are given) to a PNG."""
    from switch_app.graph.plot import plot_graph

    if (cfg.from_ is None) != (cfg.to is None):
        raise MotionError("plot: --from and --to go together")
    graph, _, _, _ = _graph(cfg.motions, cfg.graph, cfg.cache_dir)
    path = None
    if cfg.from_ is not None and cfg.to is not None:
        path = plan_from_frame(graph, cfg.from_, cfg.to, cfg.planner, cfg.planner_cfg).path
    out = plot_graph(graph, cfg.out, path=path, max_edges=cfg.max_edges)
    print(f"wrote {out}")
    return out


SUBCOMMANDS: dict[str, tuple[type, Callable[[Any], object]]] = {
    "build": (BuildConfig, run_build),
    "plan": (PlanConfig, run_plan),
    "plot": (PlotConfig, run_plot),
}
"""Subcommand name -> (config dataclass, runner); mounted by ``switch_app.cli.main``."""
DESCRIPTION = "Build, inspect, plan on and plot the skill graph of a motion library."


def main(args: Sequence[str] | None = None) -> None:
    """Parse ``switch graph ...`` arguments and run the subcommand (standalone entry)."""
    argv = list(sys.argv[1:] if args is None else args)
    cfg = tyro.extras.subcommand_cli_from_dict(
        {name: c for name, (c, _) in SUBCOMMANDS.items()},
        prog="switch graph",
        description=DESCRIPTION,
        args=argv,
    )
    runner = {c: r for c, r in SUBCOMMANDS.values()}[type(cfg)]
    try:
        runner(cfg)
    except MotionError as e:
        raise SystemExit(f"switch graph: error: {e}") from None


if __name__ == "__main__":
    main()
