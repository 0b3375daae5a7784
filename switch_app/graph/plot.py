"""Draw a skill graph: skills as rows over time, cross-skill edges, a path (layer: graph)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from switch_app.graph.planners import PlannedPath
from switch_app.graph.skill_graph import SkillGraph


def _path_points(graph: SkillGraph, path: PlannedPath) -> tuple[np.ndarray, np.ndarray]:
    """Return (x, y) of a path's frames: x = frame index, y = skill row (buffers skipped)."""
    nodes = path.nodes()
    nodes = nodes[nodes < graph.num_frames]
    return graph.frame_index[nodes].astype(float), graph.frame_skill[nodes].astype(float)


def _draw_edges(fig, ax, graph: SkillGraph, pick: np.ndarray, fps: float) -> None:
    """Draw the picked transitions as lines (i, p) -> (j, q) coloured by d."""
    from matplotlib.collections import LineCollection

    s, d = graph.trans_src[pick], graph.trans_dst[pick]
    xs = np.stack([graph.frame_index[s], graph.frame_index[d]], axis=1) / fps
    ys = np.stack([graph.frame_skill[s], graph.frame_skill[d]], axis=1)
    segments = np.stack([xs, ys], axis=-1)  # (n, 2 points, xy)
    lines = LineCollection(
        segments,
        array=graph.trans_distance[pick],
        cmap="viridis",
        linewidths=0.4,
        alpha=0.35,
        zorder=1,
    )
    ax.add_collection(lines)
    fig.colorbar(lines, ax=ax, label="d (cross-skill edge distance)", pad=0.01)


def _draw_path(ax, graph: SkillGraph, path: PlannedPath, fps: float) -> None:
    """Highlight a planned path (buffer steps are not drawn: they have no frame)."""
    px, py = _path_points(graph, path)
    ax.plot(px / fps, py, color="crimson", lw=2.5, zorder=3, label="planned path")
    ax.scatter(px[[0, -1]] / fps, py[[0, -1]], color="crimson", s=40, zorder=4)
    ax.legend(loc="upper right")


def plot_graph(
    graph: SkillGraph,
    out: Path,
    path: PlannedPath | None = None,
    max_edges: int = 3000,
    fps: float = 50.0,
    seed: int = 0,
) -> Path:
    """Save a PNG of the graph to ``out``; draws at most ``max_edges`` random cross-skill edges."""
    from matplotlib.figure import Figure

    k, m = graph.num_skills, graph.num_transitions
    fig = Figure(figsize=(12, 1.2 + 0.6 * k), dpi=120)
    ax = fig.add_subplot()
    lengths = np.diff(graph.skill_offsets) / fps
    ax.hlines(np.arange(k), 0, lengths, colors="0.3", lw=3, zorder=2)
    rng = np.random.default_rng(seed)
    pick = rng.choice(m, size=min(m, max_edges), replace=False) if m else np.zeros(0, int)
    _draw_edges(fig, ax, graph, pick, fps)
    if path is not None and path.segments:
        _draw_path(ax, graph, path, fps)
    ax.set_yticks(np.arange(k), graph.skill_names)
    ax.set_ylim(-0.6, k - 0.4)
    ax.set_xlim(0, max(lengths.max(), 1e-3) * 1.01)
    ax.set_xlabel("time in skill [s]")
    summary = graph.summary()
    ax.set_title(
        f"skill graph '{graph.library_name}': {summary['frames']} frames, "
        f"{summary['cross_skill_edges']} cross-skill edges ({m - len(pick)} not drawn), "
        f"{summary['buffer_nodes']} buffer nodes"
    )
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out
