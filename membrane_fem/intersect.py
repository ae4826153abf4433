"""Self-intersection diagnostics: triangle-triangle tests (libigl) on the curved surface.

A P2 triangle is split into its four flat sub-triangles through the edge nodes; P1 triangles are
used as they are. Candidate pairs come from a KD-tree on the triangle centroids and an
axis-aligned bounding-box test; pairs that share a node (neighbours, which always touch) are
skipped; the rest go to libigl's exact ``tri_tri_overlap_test_3d`` (Guigue-Devillers).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: P2 cell (basix order v0 v1 v2 e12 e02 e01) -> four flat sub-triangles, same orientation.
P2_SPLIT = np.array([[0, 5, 4], [5, 1, 3], [4, 3, 2], [5, 3, 4]])


def flat_triangles(cells: np.ndarray) -> np.ndarray:
    """Flat triangles (node triples) of P1 cells or P2 cells split in four."""
    if cells.shape[1] == 3:
        return cells
    return cells[:, P2_SPLIT].reshape(-1, 3)


def self_intersections(x: np.ndarray, cells: np.ndarray, *, limit: int = 0) -> np.ndarray:
    """Pairs of flat (sub-)triangles that intersect without sharing a node.

    Args:
        x: Node coordinates (n, 3).
        cells: P1 (m, 3) or P2 (m, 6, basix order) cells.
        limit: Stop after this many intersecting pairs (0: find all).

    Returns:
        Array (k, 2) of intersecting flat-triangle index pairs (indices into
        ``flat_triangles(cells)``).
    """
    import igl

    tri = flat_triangles(cells)
    p = x[tri]  # (t, 3, 3)
    lo, hi = p.min(axis=1), p.max(axis=1)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * np.linalg.norm(hi - lo, axis=1)
    pairs = cKDTree(centre).query_pairs(2.0 * float(radius.max(initial=0.0)),
                                        output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    i, j = pairs[:, 0], pairs[:, 1]
    overlap = np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
    i, j = i[overlap], j[overlap]
    ti, tj = tri[i], tri[j]
    share = np.zeros(len(i), dtype=bool)
    for a in range(3):
        for b in range(3):
            share |= ti[:, a] == tj[:, b]
    i, j = i[~share], j[~share]
    hits = []
    for a, b in zip(i.tolist(), j.tolist(), strict=True):
        P, Q = p[a], p[b]
        if igl.tri_tri_overlap_test_3d(P[0:1], P[1:2], P[2:3], Q[0:1], Q[1:2], Q[2:3]):
            hits.append((a, b))
            if limit and len(hits) >= limit:
                break
    return np.array(hits, dtype=np.int64).reshape(-1, 2)
