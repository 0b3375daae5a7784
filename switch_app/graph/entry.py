"""Entry selection: the top-k graph frames nearest to a measured robot state (layer: graph).

Online queries must answer within a 50 Hz tick, but an exact L1 search over all frames reads
every feature row (64k x 100 floats for LAFAN1: ~2.5 ms with cdist, ~7 ms with a full-D
``cKDTree(p=1)`` that cannot prune in 100 dimensions). :class:`EntryIndex` therefore retrieves
``candidates`` frames with a ``cKDTree`` over the first ``dims`` principal components
(L2 there) and re-ranks them by the exact L1 distance d, returning the best k. Measured on
LAFAN1 (8 dims, 256 candidates, noisy states): p50 0.34 ms, p99 0.66 ms, the true nearest frame
found 95% of the time and otherwise one with a similar d. Small graphs (F <= ``exact_below``,
4096 by default: one cdist row costs ~0.1 ms there) and ``exact=True`` queries use brute force
and are exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

_SVD_ROWS = 8192
"""Rows of the (subsampled) feature table the PCA basis is fitted on."""


@dataclass(frozen=True)
class Candidates:
    """Entry candidates for a robot state, nearest first."""

    nodes: np.ndarray
    """(k,) int64 frame node ids."""
    distance: np.ndarray
    """(k,) float64 c(x, v): the state distance d from the robot state to each node."""

    @property
    def similarity(self) -> float:
        """Distance to the nearest node (the scheduler compares it with its A / B thresholds)."""
        return float(self.distance[0])

    @staticmethod
    def single(node: int, distance: float = 0.0) -> Candidates:
        """Return a candidate set holding one node (e.g. the robot is known to be on it)."""
        return Candidates(np.array([node], np.int64), np.array([distance], np.float64))


class EntryIndex:
    """Approximate top-k L1 search over frame features (PCA kd-tree + exact re-rank)."""

    def __init__(
        self, features: np.ndarray, dims: int = 8, candidates: int = 256, exact_below: int = 4096
    ) -> None:
        self.features = np.ascontiguousarray(features, np.float32)  # (F, D)
        self.num_candidates = candidates
        f, d = self.features.shape
        self.brute_force = f <= max(candidates, exact_below)
        self.dims = min(dims, d)
        self._features64: np.ndarray | None = None  # cdist's dtype, built on first exact query
        if self.brute_force:
            return
        sub = self.features[:: max(1, f // _SVD_ROWS)].astype(np.float64)
        self.mean = sub.mean(axis=0)
        _, _, vt = np.linalg.svd(sub - self.mean, full_matrices=False)
        self.basis = np.ascontiguousarray(vt[: self.dims])  # (dims, D)
        self.tree = cKDTree((self.features - self.mean) @ self.basis.T)

    def query(self, x: np.ndarray, k: int = 8, exact: bool = False) -> Candidates:
        """Return the k frames nearest to a feature vector x (D,) under d, nearest first."""
        x = np.asarray(x, np.float64)
        k = min(k, len(self.features))
        if self.brute_force or exact:
            if self._features64 is None:
                self._features64 = self.features.astype(np.float64)
            d = cdist(x[None], self._features64, metric="cityblock")[0]
            nodes = np.arange(len(d))
        else:
            m = min(self.num_candidates, len(self.features))
            _, nodes = self.tree.query((x - self.mean) @ self.basis.T, k=m)
            d = np.abs(self.features[nodes] - x.astype(np.float32)).sum(axis=1, dtype=np.float64)
        if k < len(d):
            part = np.argpartition(d, k - 1)[:k]
        else:
            part = np.arange(len(d))
        order = part[np.lexsort((nodes[part], d[part]))]
        return Candidates(np.asarray(nodes[order], np.int64), d[order])
