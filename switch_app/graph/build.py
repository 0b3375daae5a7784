"""Build a SkillGraph from a motion library: exact cross-skill nearest neighbours (layer: graph).

Nearest-neighbour search: blocked exact L1 distance matrices with ``scipy.spatial.distance.cdist``
(``metric="cityblock"``), one block of source frames against all frames of one target skill
at a time, then ``argmin`` / ``argpartition`` per row. Why not ``cKDTree(p=1)``: our features
have D = 100 dimensions (29 q + 29 qdot + 14 x 3 body positions) and the joint velocities make
the data's intrinsic dimension high, so a kd-tree cannot prune; measured on LAFAN1 (12k-frame
skills) it answered exact L1 queries at ~1.2 ms each, 2.5x slower than cdist's C kernel on the
same pairs (~2.6e9 coordinate differences per second on one core). The search is exact, so the
graph is the paper's "nearest frame in every other skill", deterministic (ties -> lowest frame),
and its cost is predictable: (F / stride) x F x D differences, no Python loop over pairs. Memory
stays bounded by the block size (``_BLOCK_ELEMENTS`` distances, 32 MB).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from switch_app.graph.config import GraphCfg
from switch_app.graph.features import library_features
from switch_app.graph.skill_graph import SkillGraph, make_graph
from switch_app.motion.kinematics import gravity_b, tilt_gap
from switch_app.motion.library import MotionLibrary

_BLOCK_ELEMENTS = 4_000_000
"""Distances held at once per block (float64: 32 MB)."""


def source_frames(length: int, stride: int) -> np.ndarray:
    """Return the local frames of a skill that source cross-skill edges: every stride-th + last.

    The last frame is always a source so that a skill's end is never a dead end.
    """
    frames = np.arange(0, length, stride, dtype=np.int64)
    if frames[-1] != length - 1:
        frames = np.append(frames, length - 1)
    return frames


def nearest_in_skill(
    queries: np.ndarray, targets: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """Return the k nearest target rows (L1) of each query: (indices (Q, k), distances (Q, k)).

    Exact, blocked over queries; rows sorted by distance, ties broken by the lower index.
    """
    k = min(k, len(targets))
    block = max(1, _BLOCK_ELEMENTS // max(len(targets), 1))
    idx = np.empty((len(queries), k), np.int64)
    dist = np.empty((len(queries), k), np.float64)
    for a in range(0, len(queries), block):
        d = cdist(queries[a : a + block], targets, metric="cityblock")  # (b, T_q)
        if k == 1:
            j = d.argmin(axis=1)[:, None]
        else:
            j = np.argpartition(d, k - 1, axis=1)[:, :k]
            dj = np.take_along_axis(d, j, axis=1)
            j = np.take_along_axis(j, np.lexsort((j, dj), axis=1), axis=1)
        idx[a : a + block] = j
        dist[a : a + block] = np.take_along_axis(d, j, axis=1)
    return idx, dist


def cross_skill_neighbours(
    features: np.ndarray,
    skill_offsets: np.ndarray,
    cfg: GraphCfg,
    root_height: np.ndarray | None = None,
    root_gravity: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Find cross-skill edges: (src node (M,), dst node (M,), d (M,)) as flat frame ids.

    For each source frame (stride + last) of skill p and each other skill q, the
    ``cfg.neighbours_per_skill`` nearest frames of q under d, kept when d <= max_distance and,
    given ``root_height`` (F,) in m, when the heights differ by at most max_root_height_gap
    and, given ``root_gravity`` (F, 3) (unit, in each root frame), when the roots are tilted
    apart by at most max_tilt_gap.
    """
    feats = np.asarray(features, np.float64)
    srcs, dsts, dists = [], [], []
    k_skills = len(skill_offsets) - 1
    for p in range(k_skills):
        lo, hi = int(skill_offsets[p]), int(skill_offsets[p + 1])
        src = lo + source_frames(hi - lo, cfg.source_stride)
        for q in range(k_skills):
            if q == p:
                continue
            qlo, qhi = int(skill_offsets[q]), int(skill_offsets[q + 1])
            j, d = nearest_in_skill(feats[src], feats[qlo:qhi], cfg.neighbours_per_skill)
            keep = d <= cfg.max_distance
            if root_height is not None:
                gap = np.abs(root_height[src][:, None] - root_height[qlo + j])
                keep &= gap <= cfg.max_root_height_gap
            if root_gravity is not None:
                keep &= (
                    tilt_gap(root_gravity[src][:, None], root_gravity[qlo + j]) <= cfg.max_tilt_gap
                )
            srcs.append(np.broadcast_to(src[:, None], d.shape)[keep])
            dsts.append(qlo + j[keep])
            dists.append(d[keep])
    if not srcs:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    return np.concatenate(srcs), np.concatenate(dsts), np.concatenate(dists)


def build_graph(library: MotionLibrary, cfg: GraphCfg | None = None, key: str = "") -> SkillGraph:
    """Build the skill graph of a library: frame nodes, consecutive + cross-skill edges, buffers."""
    cfg = GraphCfg() if cfg is None else cfg
    features = library_features(library, cfg)
    lengths = [c.num_frames for c in library.clips]
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    height = np.concatenate([c.root_pos_w[:, 2] for c in library.clips])
    vz = np.concatenate([np.gradient(c.root_pos_w[:, 2]) * c.fps for c in library.clips])
    quat = np.concatenate([c.root_quat_w for c in library.clips]).astype(np.float64)
    src, dst, d = cross_skill_neighbours(
        features, offsets, cfg, root_height=height, root_gravity=gravity_b(quat)
    )
    return make_graph(
        library.skill_names,
        lengths,
        features,
        src,
        dst,
        d,
        cfg,
        key=key,
        library_name=library.name,
        height_gap=np.abs(height[src] - height[dst]),
        vz_gap=np.abs(vz[src] - vz[dst]),
    )
