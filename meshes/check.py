"""Topological checks of a triangulated surface (numpy only, run on rank 0).

A vesicle membrane must be a closed, edge-manifold, consistently oriented surface whose normals
point outward (positive signed volume). These checks run on the corner (P1) connectivity before the
mesh is handed to dolfinx, so every bad mesh is refused with a message, never simulated.
"""

from __future__ import annotations

import numpy as np


class MeshError(ValueError):
    """A mesh that membrane-fem cannot use (open, non-manifold, mis-oriented, degenerate)."""


def signed_volume(x: np.ndarray, tris: np.ndarray) -> float:
    """Volume enclosed by a flat triangulation, (1/6) sum x0 . (x1 x x2); positive if outward."""
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def check_closed_oriented(x: np.ndarray, tris: np.ndarray) -> None:
    """Refuse a surface that is not closed, manifold, consistently and outwardly oriented.

    Args:
        x: Vertex coordinates, shape (n, 3).
        tris: Corner connectivity, shape (m, 3), indices into ``x``.

    Raises:
        MeshError: With the first defect found and how many edges/faces show it.
    """
    tris = np.asarray(tris, dtype=np.int64)
    if tris.ndim != 2 or tris.shape[1] != 3 or len(tris) == 0:
        raise MeshError(f"expected a non-empty (m, 3) triangle array, got shape {tris.shape}")
    if tris.min() < 0 or tris.max() >= len(x):
        raise MeshError("triangle indices out of range of the vertex array")
    if np.any((tris[:, 0] == tris[:, 1]) | (tris[:, 1] == tris[:, 2]) | (tris[:, 0] == tris[:, 2])):
        raise MeshError("degenerate triangle (repeated vertex)")
    area2 = np.linalg.norm(
        np.cross(x[tris[:, 1]] - x[tris[:, 0]], x[tris[:, 2]] - x[tris[:, 0]]), axis=1
    )
    if np.any(area2 <= 1e-14 * max(float(area2.max()), 1e-300)):
        raise MeshError(f"{int(np.sum(area2 <= 0))} zero-area triangle(s)")
    # Directed edges: each undirected edge of a closed oriented manifold occurs exactly twice,
    # once in each direction.
    directed = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    undirected = np.sort(directed, axis=1)
    key_u, count_u = np.unique(undirected, axis=0, return_counts=True)
    if np.any(count_u > 2):
        raise MeshError(
            f"non-manifold surface: {int(np.sum(count_u > 2))} edge(s) shared by more than "
            "two faces"
        )
    if np.any(count_u == 1):
        raise MeshError(
            f"open surface: {int(np.sum(count_u == 1))} boundary edge(s); a vesicle must be closed"
        )
    key_d, count_d = np.unique(directed, axis=0, return_counts=True)
    if np.any(count_d > 1):
        raise MeshError(
            f"inconsistent orientation: {int(np.sum(count_d > 1))} edge(s) traversed twice in the "
            "same direction (neighbouring faces have opposite normals)"
        )
    # Vertex-manifold and connected are implied for the meshes we make; check connectivity.
    used = np.unique(tris)
    if len(used) != len(x):
        raise MeshError(f"{len(x) - len(used)} vertex/vertices belong to no triangle")
    chi = len(x) - len(key_u) + len(tris)
    if chi != 2:
        raise MeshError(
            f"Euler characteristic {chi} != 2: the surface is not a single sphere-like component"
        )
    if signed_volume(x, tris) <= 0:
        raise MeshError("normals point inward (negative enclosed volume); reverse the triangles")
