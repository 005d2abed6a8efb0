"""Contour error: Euclidean distance from the actual position to the reference path (extraction §6 item 15).

The reference path is the polyline through the reference samples (spacing <= speed * T, 10 um at
10 mm/s and 1 kHz). For each actual point the nearest ``candidates`` vertices are found with a
k-d tree and the distance to the segments on both sides of each is taken; the table value is the
maximum over the trial ("Contour Error" column of Table 1 is a maximum, extraction §5.4).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


class ContourMetric:
    """Distance-to-path evaluator for one reference path (N x D, D = 2 or 3) [m]."""

    def __init__(self, path, candidates: int = 8):
        path = np.asarray(path, dtype=np.float64)
        keep = np.r_[True, np.any(np.diff(path, axis=0) != 0, axis=1)]  # drop repeated (paused) points
        self.vertices = path[keep]
        self.tree = cKDTree(self.vertices)
        self.candidates = min(candidates, len(self.vertices))

    def distances(self, actual) -> np.ndarray:
        """Distance [m] of every actual point (N x D) to the reference polyline."""
        actual = np.asarray(actual, dtype=np.float64)
        _, idx = self.tree.query(actual, k=self.candidates)
        idx = idx.reshape(len(actual), -1)
        v, last = self.vertices, len(self.vertices) - 1
        best = np.full(len(actual), np.inf)
        for start in (idx - 1, idx):  # segment before and after each candidate vertex
            a = np.clip(start, 0, last)
            b = np.clip(start + 1, 0, last)
            pa, ab = v[a], v[b] - v[a]
            rel = actual[:, None, :] - pa
            denom = np.einsum("nkd,nkd->nk", ab, ab)
            t = np.clip(np.einsum("nkd,nkd->nk", rel, ab) / np.where(denom > 0, denom, 1.0), 0.0, 1.0)
            d = np.linalg.norm(rel - t[..., None] * ab, axis=2)
            best = np.minimum(best, d.min(axis=1))
        return best

    def max_error(self, actual) -> float:
        """Maximum contour error [m] of one trial."""
        return float(self.distances(actual).max())
