"""Remeshing of a P2 surface: a new triangulation of the same curved shape (rank 0, numpy).

The model's state is the shape alone (docs/formulation.md: the tension is a Lagrange multiplier
and the curvature is recomputed from X every step), so a run may swap its mesh for another one
of the same surface and go on. Tangential redistribution (:mod:`membrane_fem.redistribute`)
keeps the connectivity; a narrowing neck, where the flow squeezes the ring of cells around it,
needs fewer cells around the neck, i.e. a new connectivity. This module makes it:

1. The corner triangles (the P1 mesh of the vertices) are remeshed isotropically to a target
   edge length h with Botsch & Kobbelt's split / collapse / flip / smooth iteration
   (gpytoolbox ``remesh_botsch``, its vertices projected back onto the corner triangles).
2. Every new vertex and every new edge's chord midpoint is lifted onto the *curved* surface:
   its closest point on the old corner triangles gives a cell c and barycentric coordinates
   (l0, l1, l2), and the point is placed at X_c(l1, l2), the old cell's P2 map. The lift is
   continuous across cells (the P2 maps agree on shared edges), so the new mesh interpolates the
   old curved surface, and every new node lies on it.
3. The new cells are written in basix P2 order (corners, then edges 12, 02, 01). A cell that a
   lifted edge node folds over (where the surface bends on the scale of a cell) gets straight
   edges instead, up to three rounds; a mesh that still inverts is refused.

The default target h = sqrt(2 A / (sqrt(3) N)) is the edge of an equilateral triangulation with
the current area A and vertex count N, so the resolution stays what the run started with.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from membrane_fem.geometry import equilateral_edge_length
from membrane_fem.intersect import self_intersections
from meshes.check import MeshError, check_closed_oriented

#: Reference coordinates of the six P2 nodes (basix order: corners, then edges 12, 02, 01).
P2_NODES = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [0.0, 0.5], [0.5, 0.0]])
#: Local corner pairs of the edge nodes in basix P2 order (columns 3, 4, 5: edges 12, 02, 01).
EDGE_ENDS = np.array([[1, 2], [0, 2], [0, 1]])


@dataclasses.dataclass(frozen=True)
class RemeshResult:
    """The new P2 surface and what the remeshing changed (units R)."""

    x: np.ndarray  # (n, 3) node coordinates
    cells: np.ndarray  # (m, 6) basix P2 connectivity
    h: float  # target edge length
    vertices_before: int
    vertices_after: int
    straightened: int  # edges given a straight P2 node because a curved one inverted a cell
    quality_before: float  # min corner-triangle quality
    quality_after: float
    area_before: float  # of the curved (P2) surfaces
    area_after: float
    volume_before: float
    volume_after: float
    intersections_before: int = 0  # self-intersecting flat sub-triangle pairs (a sheet through
    intersections_after: int = 0  # another where contact did not hold them apart)


def p2_basis(r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The six P2 basis functions (basix order) at reference points; shape r.shape + (6,)."""
    l0, l1, l2 = 1.0 - r - s, r, s
    return np.stack([l0 * (2 * l0 - 1), l1 * (2 * l1 - 1), l2 * (2 * l2 - 1),
                     4 * l1 * l2, 4 * l0 * l2, 4 * l0 * l1], axis=-1)


def _p2_basis_grad(r: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    l0, l1, l2 = 1.0 - r - s, r, s
    dr = np.stack([-(4 * l0 - 1), 4 * l1 - 1, 0 * r, 4 * l2, -4 * l2, 4 * (l0 - l1)], axis=-1)
    ds = np.stack([-(4 * l0 - 1), 0 * r, 4 * l2 - 1, 4 * l1, 4 * (l0 - l2), -4 * l1], axis=-1)
    return dr, ds


#: Strang-Fix 6-point rule, exact for degree 4 on the reference triangle (weights sum to 1/2).
_QR = np.array([[0.816847572980459, 0.091576213509771], [0.091576213509771, 0.816847572980459],
                [0.091576213509771, 0.091576213509771], [0.108103018168070, 0.445948490915965],
                [0.445948490915965, 0.108103018168070], [0.445948490915965, 0.445948490915965]])
_QW = np.array([0.109951743655322] * 3 + [0.223381589678011] * 3) / 2.0


def area_volume(x: np.ndarray, cells: np.ndarray) -> tuple[float, float]:
    """Area and enclosed volume (1/3) int X.n dA of a P2 (or P1) surface, by quadrature."""
    if cells.shape[1] == 3:
        a, b, c = x[cells[:, 0]], x[cells[:, 1]], x[cells[:, 2]]
        cr = np.cross(b - a, c - a)
        return (float(0.5 * np.linalg.norm(cr, axis=1).sum()),
                float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0))
    xc = x[cells]  # (m, 6, 3)
    phi = p2_basis(_QR[:, 0], _QR[:, 1])  # (q, 6)
    dr, ds = _p2_basis_grad(_QR[:, 0], _QR[:, 1])
    X = np.einsum("qd,mdk->mqk", phi, xc)
    j = np.cross(np.einsum("qd,mdk->mqk", dr, xc), np.einsum("qd,mdk->mqk", ds, xc))
    area = float(np.einsum("q,mq->", _QW, np.linalg.norm(j, axis=2)))
    volume = float(np.einsum("q,mq->", _QW, np.einsum("mqk,mqk->mq", X, j)) / 3.0)
    return area, volume


#: Where the inversion test evaluates the P2 Jacobian normal (as geometry.InversionCheck).
_CHECK = np.array([[0, 0], [1, 0], [0, 1], [0.5, 0], [0.5, 0.5], [0, 0.5], [1 / 3, 1 / 3]])


def inverted(x: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Cells whose P2 Jacobian normal, at the corners, edge midpoints and centroid, points
    against the normal of the flat corner triangle (the test of geometry.InversionCheck)."""
    xc = x[cells]
    dr, ds = _p2_basis_grad(_CHECK[:, 0], _CHECK[:, 1])
    nrm = np.cross(np.einsum("qd,mdk->mqk", dr, xc), np.einsum("qd,mdk->mqk", ds, xc))
    flat = np.cross(xc[:, 1] - xc[:, 0], xc[:, 2] - xc[:, 0])
    return np.any(np.einsum("mqk,mk->mq", nrm, flat) <= 0.0, axis=1)


def _quality(x: np.ndarray, tris: np.ndarray) -> np.ndarray:
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    s = ((b - a) ** 2).sum(1) + ((c - b) ** 2).sum(1) + ((a - c) ** 2).sum(1)
    return 4.0 * np.sqrt(3.0) * area / np.maximum(s, 1e-300)


#: The four flat sub-triangles of a P2 cell through its six nodes (local indices, same
#: orientation as the cell).
_SUB = np.array([[0, 5, 4], [5, 1, 3], [4, 3, 2], [5, 3, 4]])


def split_p2(cells: np.ndarray) -> np.ndarray:
    """The flat triangulation through all P2 nodes: four sub-triangles per cell, (4m, 3)."""
    return cells[:, _SUB].reshape(-1, 3)


def _lift(points: np.ndarray, x: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Points near the P2 surface (x, cells) lifted onto it through their closest points on its
    flat sub-triangles (:func:`split_p2`): the closest point's barycentric coordinates in its
    sub-triangle give reference coordinates (r, s) in the parent cell, where the cell's P2 map
    is evaluated."""
    import gpytoolbox

    sub = split_p2(cells)
    # the closest point's sub-triangle and its barycentric coordinates there
    _, face, bary = gpytoolbox.squared_distance(points, x, F=sub, use_cpp=True)
    face = np.asarray(face, dtype=np.int64)
    cell, k = face // 4, face % 4
    ref = P2_NODES[_SUB[k]]  # (p, 3, 2): the sub-triangle's corners in the cell's reference
    rs = np.einsum("pj,pjd->pd", np.asarray(bary), ref)
    return np.einsum("pd,pdk->pk", p2_basis(rs[:, 0], rs[:, 1]), x[cells[cell]])


#: Target edge lengths tried, as multiples of h, until a remesh needs no straight edge (the
#: first with the fewest otherwise). A straight P2 edge is a kink in the new surface: measured
#: on the Gamma = 1 folding run (412 vertices, docs/robustness.md, "Remeshing a closing neck"),
#: remeshes with 3-6 straight edges raised E_b by 4.4-8.3, those without by 1.3-2.9.
H_SCALES = (1.0, 0.97, 1.03, 0.94, 1.06)


def remesh(x: np.ndarray, cells: np.ndarray, *, h: float | None = None,
           iterations: int = 10, scales: tuple[float, ...] = H_SCALES) -> RemeshResult:
    """A new P2 mesh of the curved surface (x, cells), with edges near ``h``.

    Where the surface bends on the scale of a cell, a lifted edge node can fold its cell over,
    and that edge is left straight (a kink). The remesh is then tried again at the target edge
    lengths ``scales`` x h, in turn, until one needs no straight edge; if none does, the first
    with the fewest is kept (``RemeshResult.h`` is the length used).

    Args:
        x: Node coordinates (all P2 nodes), shape (n, 3).
        cells: Basix P2 connectivity, shape (m, 6), outward oriented.
        h: Target edge length; default the equilateral edge for the current area and vertex count.
        iterations: Botsch-Kobbelt iterations.
        scales: Multiples of h to try (``(1.0,)``: h only).

    Raises:
        MeshError: If the new mesh is not a closed, consistently outward-oriented surface.
    """
    x = np.asarray(x, dtype=np.float64)
    cells = np.asarray(cells, dtype=np.int64)
    if cells.ndim != 2 or cells.shape[1] != 6:
        raise MeshError(f"remeshing needs a P2 mesh (m, 6) cells, got shape {cells.shape}")
    if h is None:
        h = equilateral_edge_length(area_volume(x, cells)[0], len(np.unique(cells[:, :3])))
    if not (np.isfinite(h) and h > 0):
        raise MeshError(f"remesh target edge length must be positive, got {h!r}")
    best, error = None, None
    for s in scales:
        try:
            r = _remesh_once(x, cells, h * s, iterations)
        except MeshError as e:  # kept if no length gives a valid mesh
            error = error or e
            continue
        if best is None or r.straightened < best.straightened:
            best = r
        if r.straightened == 0:
            break
    if best is None:
        raise error
    # the intersection counts (the costliest checks) once, for the mesh kept
    return dataclasses.replace(best, intersections_before=len(self_intersections(x, cells)),
                               intersections_after=len(self_intersections(best.x, best.cells)))


def _remesh_once(x: np.ndarray, cells: np.ndarray, h: float, iterations: int) -> RemeshResult:
    """:func:`remesh` at one target edge length (without the intersection counts)."""
    import gpytoolbox

    verts, tris = np.unique(cells[:, :3], return_inverse=True)
    tris = tris.reshape(-1, 3)
    xv = x[verts]
    area0, volume0 = area_volume(x, cells)
    # the flat triangulation through all P2 nodes follows the curved cells far more closely
    # than the corner triangles, which fold over where a cell bends strongly
    used, sub = np.unique(split_p2(cells), return_inverse=True)
    v1, f1 = gpytoolbox.remesh_botsch(x[used], sub.reshape(-1, 3).astype(np.int32),
                                      i=iterations, h=h, project=True)
    v1 = np.asarray(v1, dtype=np.float64)
    f1 = np.asarray(f1, dtype=np.int64)
    v_new = _lift(v1, x, cells)
    # unique edges of the new triangles, in the basix order of each cell's edge nodes
    local = np.stack([f1[:, EDGE_ENDS[k]] for k in range(3)], axis=1)  # (m, 3, 2)
    keys = np.sort(local.reshape(-1, 2), axis=1)
    edges, inverse = np.unique(keys, axis=0, return_inverse=True)
    mid = 0.5 * (v1[edges[:, 0]] + v1[edges[:, 1]])
    e_new = _lift(mid, x, cells)
    x_new = np.concatenate([v_new, e_new])
    cells_new = np.concatenate([f1, len(v_new) + inverse.reshape(-1, 3)], axis=1)
    check_closed_oriented(v_new, f1)
    # Where the surface bends on the scale of a cell, a lifted edge node can fold its cell over:
    # such cells get straight edges (chord midpoints; a flat cell cannot invert), at most three
    # rounds, since a straightened edge also changes the neighbour across it.
    straight = np.zeros(len(edges), dtype=bool)
    for _ in range(3):
        bad = inverted(x_new, cells_new)
        if not bad.any():
            break
        e_bad = cells_new[bad, 3:].ravel() - len(v_new)
        straight[e_bad] = True
        x_new[len(v_new) + e_bad] = 0.5 * (v_new[edges[e_bad, 0]] + v_new[edges[e_bad, 1]])
    nbad = int(inverted(x_new, cells_new).sum())
    if nbad:
        raise MeshError(f"the remeshed surface has {nbad} inverted cell(s) even with straight "
                        "edges")
    area1, volume1 = area_volume(x_new, cells_new)
    if not volume1 > 0:
        raise MeshError(f"the remeshed surface encloses a non-positive volume ({volume1:.3g})")
    return RemeshResult(
        x=x_new, cells=cells_new, h=h, vertices_before=len(verts), vertices_after=len(v_new),
        straightened=int(straight.sum()),
        quality_before=float(_quality(xv, tris).min()),
        quality_after=float(_quality(v_new, f1).min()),
        area_before=area0, area_after=area1, volume_before=volume0, volume_after=volume1)
