"""Buffer-node counts and training / deployment edge weights of cross-skill hops (layer: graph).

Buffer rule (default ``skillmimic``). SkillMimic-V2 maps a similarity s in (0, 1] to
N = 0 if s > 0.5 else min(-floor(log10 s), N_max). We define s = 10**(-d / scale), so
-log10 s = d / scale and the rule becomes a staircase in d: no buffer for d < scale * log10 2,
then N = ceil(d / scale) (one node per ``scale`` of distance), capped at N_max. It is thus the
"linear rule in d" with a dead zone, which keeps the paper's reference (SkillMimic) while
the single knob ``buffer_distance_scale`` reads as "distance one buffer step bridges".
At the default scale 10, a median LAFAN1 nearest-neighbour gap (d ~ 50) gets 5 nodes (0.1 s)
and the cap (10 nodes, 0.2 s) is reached at d = 100, where ``max_distance`` cuts edges.

A hop whose root (pelvis) heights differ by more than ``hop_height_free`` also pays
``hop_height_weight`` per m of the excess at deployment: buffers last at most
0.2 s, too short to drop or rise a squat's depth. Likewise a hop whose root vertical
velocities differ by more than ``hop_vz_free`` pays ``hop_vz_weight`` per m/s of the excess
(a still stance into a reference that is sitting down).

Costs on a hop u -> b_1 -> ... -> b_N -> v (N buffer nodes, N + 1 edges):
- training weight: d on the first edge, 0 on the buffer edges (total d, the paper's w_train);
- deployment cost: w_d * d + lambda_sw (+ the root's excess costs) on the first edge and 1
  per buffer edge when ``count_buffer_steps`` (total w_d * d + lambda_sw + N: buffer steps
  take time just like the consecutive steps that cost 1, so a long bridge is not free),
  else (w_d * d + lambda_sw) / (N + 1) on every edge (with w_d = 1, total d + lambda_sw:
  the paper's formula verbatim). w_d is ``GraphCfg.hop_distance_weight``.
"""

from __future__ import annotations

import numpy as np

from switch_app.graph.config import GraphCfg


def num_buffer_nodes(distance: np.ndarray, cfg: GraphCfg) -> np.ndarray:
    """Return the buffer-node count (int32, same shape) for cross-skill gaps ``distance``."""
    d = np.asarray(distance, np.float64)
    cap = cfg.max_buffer_nodes
    if cfg.buffer_rule == "none" or cap == 0:
        return np.zeros(d.shape, np.int32)
    if cfg.buffer_rule == "skillmimic":
        log10_s = -d / cfg.buffer_distance_scale  # s = 10 ** (-d / scale)
        n = np.where(log10_s > np.log10(0.5), 0.0, -np.floor(log10_s))
    else:  # linear
        n = np.ceil((d - cfg.buffer_free_distance) / cfg.buffer_distance_scale)
    return np.clip(n, 0, cap).astype(np.int32)


def _excess(gap: np.ndarray | None, free: float, weight: float) -> np.ndarray | float:
    """Return weight * max(gap - free, 0), or 0 without gaps."""
    if gap is None or weight == 0:
        return 0.0
    return weight * np.maximum(np.asarray(gap, np.float64) - free, 0.0)


def _gap_and_switch_cost(distance: np.ndarray, cfg: GraphCfg, root_gap: tuple | None) -> np.ndarray:
    """Return a hop's cost before buffer steps: w_d * d + lambda_sw + the root's excess.

    ``root_gap`` is (|dz| (M,) m, |dvz| (M,) m/s) or None (no root cost).
    """
    d = cfg.hop_distance_weight * np.asarray(distance, np.float64) + cfg.switch_penalty
    if root_gap is not None:
        dz, dvz = root_gap
        d = d + _excess(dz, cfg.hop_height_free, cfg.hop_height_weight)
        d = d + _excess(dvz, cfg.hop_vz_free, cfg.hop_vz_weight)
    return d


def hop_edge_costs(
    distance: np.ndarray,
    num_buffers: np.ndarray,
    cfg: GraphCfg,
    root_gap: tuple | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Return (first-edge cost (M,), per-buffer-edge cost (M,)) of hops; sums equal hop_cost."""
    d = _gap_and_switch_cost(distance, cfg, root_gap)
    n = np.asarray(num_buffers, np.float64)
    if cfg.count_buffer_steps:
        return d, np.ones_like(d)
    share = d / (n + 1.0)
    return share, share


def hop_cost(
    distance: np.ndarray,
    num_buffers: np.ndarray,
    cfg: GraphCfg,
    root_gap: tuple | None = None,
) -> np.ndarray:
    """Return the total deployment cost of cross-skill hops: w_d * d + lambda_sw (+ N).

    Given ``root_gap`` (|dz| m, |dvz| m/s), their excess costs are added. It is the sum of
    the hop's chain of edges, ``hop_edge_costs``.
    """
    first, per_buffer = hop_edge_costs(distance, num_buffers, cfg, root_gap)
    return first + np.asarray(num_buffers, np.float64) * per_buffer
