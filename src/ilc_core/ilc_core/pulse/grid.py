"""Uncertainty grids over the polytope of vertex models, for the worst-case lower bound gamma_LB.

The vertices are points c_i = [numerator_i, denominator_i] in coefficient space. Their affine hull
is found by an SVD of the centred points. When it is 2-D (the paper's case: Delta = [Delta1, Delta2])
the grid is a box grid of ``points`` x ``points`` over the bounding box of the projected vertices,
masked to their convex hull (Delaunay find_simplex), plus the vertices and ``points`` samples on
every hull edge (extraction 2.7, A3). 1-D hulls are sampled along the segment; hulls of dimension
> 2 by the vertices, all vertex-pair edges and Dirichlet-distributed interior points (seeded).
The first V rows of the grid are the vertices, in request order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, Delaunay


@dataclass(frozen=True)
class UncertaintyGrid:
    coefficients: np.ndarray   # (G, 2 (m+1)) numerator and denominator coefficients per point
    coordinates: np.ndarray    # (G, r) coordinates in the affine hull (for reporting the argmax)
    n_vertices: int
    kind: str                  # "masked-box", "segment", "vertex", "dirichlet"

    @property
    def size(self) -> int:
        return self.coefficients.shape[0]


def _affine_frame(points: np.ndarray):
    center = points.mean(axis=0)
    scale = np.maximum(np.abs(points).max(axis=0), 1e-300)
    U, s, Vt = np.linalg.svd((points - center) / scale, full_matrices=False)
    rank = int(np.sum(s > s[0] * 1e-9)) if s.size and s[0] > 0 else 0
    basis = Vt[:rank]  # rows: directions in scaled coefficient space
    return center, scale, basis


def polytope_grid(vnum: np.ndarray, vden: np.ndarray, points: int = 101, seed: int = 0) -> UncertaintyGrid:
    """The grid described in the module docstring for vertex TFs (V, m+1)."""
    verts = np.hstack([vnum, vden])
    center, scale, basis = _affine_frame(verts)
    coords_v = ((verts - center) / scale) @ basis.T
    rank = basis.shape[0]
    if rank == 0:
        extra, kind = np.zeros((0, 0)), "vertex"
    elif rank == 1:
        lo, hi = coords_v.min(), coords_v.max()
        extra, kind = np.linspace(lo, hi, points)[:, None], "segment"
    elif rank == 2:
        extra, kind = _masked_box(coords_v, points), "masked-box"
    else:
        extra, kind = _dirichlet(coords_v, points, seed), "dirichlet"
    coords = np.vstack([coords_v, extra]) if extra.size else coords_v
    coefs = center + (coords @ basis) * scale if rank else np.repeat(verts[:1], len(coords), axis=0)
    coefs[: len(verts)] = verts  # exact vertices
    return UncertaintyGrid(coefs, coords, len(verts), kind)


def _masked_box(coords_v: np.ndarray, points: int) -> np.ndarray:
    lo, hi = coords_v.min(axis=0), coords_v.max(axis=0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], points), np.linspace(lo[1], hi[1], points))
    box = np.column_stack([gx.ravel(), gy.ravel()])
    tri = Delaunay(coords_v)
    inside = tri.find_simplex(box, tol=1e-12) >= 0
    edges = _edge_points(coords_v, ConvexHull(coords_v).simplices, points)
    return np.vstack([box[inside], edges])


def _dirichlet(coords_v: np.ndarray, points: int, seed: int) -> np.ndarray:
    v = len(coords_v)
    edges = _edge_points(coords_v, [(a, b) for a in range(v) for b in range(a + 1, v)], points)
    alpha = np.random.default_rng(seed).dirichlet(np.ones(v), size=points * points // 2)
    return np.vstack([edges, alpha @ coords_v])


def _edge_points(coords_v: np.ndarray, pairs, points: int) -> np.ndarray:
    """``points`` - 2 interior samples on the segment between each vertex pair (a, b)."""
    t = np.linspace(0.0, 1.0, points)[1:-1, None]
    return np.vstack([coords_v[a] + t * (coords_v[b] - coords_v[a]) for a, b in pairs])
