"""Shape measures of one frame: principal moments, the symmetry axis, and the rim of an
invagination (where the surface turns from facing away from its centroid to facing it), on the
mesh's corner triangles or on the flat triangulation through all its nodes."""

from __future__ import annotations

import numpy as np

from membrane_fem.intersect import flat_triangles


def _principal(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Centroid, principal second moments w and axes v of the nodes, and the index of the
    moment that differs most from the other two (the symmetry axis)."""
    c = x.mean(axis=0)
    w, v = np.linalg.eigh((x - c).T @ (x - c) / len(x))
    gaps = [abs(w[k] - np.mean(np.delete(w, k))) for k in range(3)]
    return c, w, v, int(np.argmax(gaps))


def symmetry_axis(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid of the nodes and the principal axis whose moment differs most from the other
    two (the axis of a cup, a discocyte or a stomatocyte)."""
    c, _, v, k = _principal(x)
    return c, v[:, k]


def moment_spread(x: np.ndarray) -> float:
    """|w_1 - w_2| / mean(w_1, w_2) of the two principal second moments of the nodes
    perpendicular to :func:`symmetry_axis`: 0 for a surface of revolution (an axisymmetric
    cup, discocyte or stomatocyte), ~1e-3 for the meshed sphere."""
    _, w, _, k = _principal(x)
    o = np.delete(w, k)
    return float(abs(o[0] - o[1]) / o.mean())


def _facing_loops(x: np.ndarray, cells: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """The loops of edges between corner triangles that face away from the centroid c
    (n . (x_f - c) > 0) and triangles that face it, largest first: each an (k, 2) array of
    vertex pairs (a connected set of such edges); and c."""
    tri = np.asarray(cells)[:, :3]
    a, b, c3 = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    n = np.cross(b - a, c3 - a)
    c = x[np.unique(tri)].mean(axis=0)
    side = np.einsum("ij,ij->i", n, (a + b + c3) / 3.0 - c) > 0
    if side.all() or not side.any():
        return [], c
    edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    face = np.tile(np.arange(len(tri)), 3)
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    e, f = edges[order], face[order]
    pair = np.all(e[1:] == e[:-1], axis=1)  # the two faces of each edge are adjacent rows
    k = np.flatnonzero(pair)
    cut = e[k][side[f[k]] != side[f[k + 1]]]
    if len(cut) == 0:
        return [], c
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nv = len(x)
    g = coo_matrix((np.ones(len(cut)), (cut[:, 0], cut[:, 1])), shape=(nv, nv))
    _, label = connected_components(g, directed=False)
    comp = label[cut[:, 0]]
    sizes = np.bincount(comp)
    return [cut[comp == j] for j in np.argsort(-sizes, kind="stable") if sizes[j] > 0], c


def rim_loops(x: np.ndarray, cells: np.ndarray, *, min_edges: int = 6) -> int:
    """The number of loops (of at least ``min_edges`` edges) between corner triangles facing
    away from the centroid and triangles facing it (:func:`rim`). The paper's folded shape, an
    inner compartment around the centroid joined to the outer sheet by one neck, has exactly one,
    at its mouth; a sphere has none. Two invaginations from opposite sides, whose inner sheets
    do not enclose the centroid, have more (measured on 800 vertices: 2 at Gamma = 0.875, 1.25
    and 2, 3 at 1.5 and 3), and the neck of :func:`neck_radius` is then not the paper's."""
    return sum(len(loop) >= min_edges for loop in _facing_loops(x, cells)[0])


def rim(x: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The rim of an invagination: where the corner triangles turn from facing away from the
    centroid c (n . (x_f - c) > 0, the outer sheet) to facing it (the inner sheet, whose outward
    normal points into the invagination).

    The edges between faces of opposite sign form loops; the loop with the most edges is the rim.
    Returns its centre, the unit normal of its best-fit plane (oriented away from c: toward the
    open end) and its mean radius about that axis; None if no face faces c, or the loop is not
    near-planar (smallest/largest singular value of its points above 0.35: a wrinkle, not a rim).
    """
    loops, c = _facing_loops(x, cells)
    if not loops or len(loops[0]) < 3:
        return None
    loop = loops[0]
    pts = 0.5 * (x[loop[:, 0]] + x[loop[:, 1]])
    centre = pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(pts - centre, full_matrices=False)
    if len(pts) < 6 or sv[2] > 0.35 * sv[0]:
        return None
    axis = vt[2] if np.dot(vt[2], centre - c) >= 0 else -vt[2]
    q = pts - centre
    radius = float(np.mean(np.linalg.norm(q - np.outer(q @ axis, axis), axis=1)))
    return centre, axis, radius


def flat_surface(x: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The flat triangulation through all nodes of a mesh: the four sub-triangles of each P2
    cell (m, 6), or the triangles themselves (m, 3); returned as compact (V, F), unused nodes
    dropped. Its chord error to the curved P2 surface is O(h^2), a quarter of the corner
    triangles'."""
    cells = np.asarray(cells)
    tri = flat_triangles(cells) if cells.shape[1] == 6 else cells[:, :3]
    used, inverse = np.unique(tri, return_inverse=True)
    return np.asarray(x, dtype=float)[used], inverse.reshape(-1, 3)


def volume_centroid(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Centroid of the volume enclosed by the closed triangulation (V, F), either orientation
    (divergence theorem over the tetrahedra from the origin): unlike the mean of the nodes it
    does not depend on where the mesh puts them."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    return (vol[:, None] * (a + b + c)).sum(axis=0) / (4.0 * vol.sum())


def rim_curve(V: np.ndarray, F: np.ndarray, c: np.ndarray) -> list[np.ndarray]:
    """The zero level set of g = n . (x - c) on the triangulation (V, F): the curve where the
    surface turns from facing away from ``c`` (the outer sheet) to facing it (the inner sheet of
    an invagination). g is evaluated at the nodes (area-weighted node normals) and interpolated
    linearly, so the curve moves continuously with the surface, not in mesh edges.

    Returns:
        Its connected pieces, longest first, each an (k, 2, 3) array of k segments (empty if g
        does not change sign: no face turns toward c).
    """
    a, b, cc = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    fn = np.cross(b - a, cc - a)
    vn = np.zeros_like(V)
    for k in range(3):
        np.add.at(vn, F[:, k], fn)
    g = np.einsum("ij,ij->i", vn, V - c)
    pos = g >= 0
    if pos.all() or not pos.any():
        return []
    local = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    edges, eid = np.unique(np.sort(local, axis=1), axis=0, return_inverse=True)
    eid = eid.reshape(3, -1).T  # (m, 3): the edge ids of each triangle
    cut = pos[edges[:, 0]] != pos[edges[:, 1]]
    gi, gj = g[edges[:, 0]], g[edges[:, 1]]
    lam = np.where(cut, gi / np.where(cut, gi - gj, 1.0), 0.0)
    p = V[edges[:, 0]] + lam[:, None] * (V[edges[:, 1]] - V[edges[:, 0]])
    fc = cut[eid]
    tri = np.flatnonzero(fc.sum(axis=1) == 2)  # a sign change cuts two edges of a triangle
    pair = eid[tri][fc[tri]].reshape(-1, 2)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    ne = len(edges)
    graph = coo_matrix((np.ones(len(pair)), (pair[:, 0], pair[:, 1])), shape=(ne, ne))
    _, label = connected_components(graph, directed=False)
    comp = label[pair[:, 0]]
    seg = p[pair]  # (k, 2, 3)
    length = np.bincount(comp, weights=np.linalg.norm(seg[:, 0] - seg[:, 1], axis=1))
    return [seg[comp == j] for j in np.argsort(-length, kind="stable") if length[j] > 0]


def _line_hits(V: np.ndarray, F: np.ndarray, origin: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The parameters s at which the line origin + s a crosses the triangles (V, F)."""
    v0, v1, v2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    e1, e2 = v1 - v0, v2 - v0
    p = np.cross(a, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-14
    det = np.where(ok, det, 1.0)
    t = origin - v0
    u = np.einsum("ij,ij->i", t, p) / det
    q = np.cross(t, e1)
    v = (q @ a) / det
    s = np.einsum("ij,ij->i", e2, q) / det
    return s[ok & (u >= 0) & (v >= 0) & (u + v <= 1)]


def surface_rim(x: np.ndarray, cells: np.ndarray, *,
                planarity: float = 0.35) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The rim of an invagination, measured on the surface (:func:`flat_surface`): the longest
    piece of :func:`rim_curve` about the volume centroid c, with its centre and plane by
    length-weighted least squares. Returns the centre, the plane's unit normal oriented away
    from c (toward the open end: the axis) and the piece's mean radius about that axis; None if
    there is no piece of at least six segments, or it is not near-planar (sqrt of the least /
    largest eigenvalue of its second moments above ``planarity``: a wrinkle, not a rim)."""
    V, F = flat_surface(x, cells)
    return _rim_of(V, F, volume_centroid(V, F), planarity)


def _rim_of(V: np.ndarray, F: np.ndarray, c: np.ndarray,
            planarity: float) -> tuple[np.ndarray, np.ndarray, float] | None:
    """:func:`surface_rim` on the triangulation (V, F) about c."""
    pieces = rim_curve(V, F, c)
    if not pieces or len(pieces[0]) < 6:
        return None
    seg = pieces[0]
    mid = seg.mean(axis=1)
    w = np.linalg.norm(seg[:, 0] - seg[:, 1], axis=1)
    centre = (w[:, None] * mid).sum(axis=0) / w.sum()
    q = mid - centre
    lam, vec = np.linalg.eigh(np.einsum("k,ki,kj->ij", w, q, q) / w.sum())
    if np.sqrt(max(lam[0], 0.0) / lam[2]) > planarity:
        return None
    a = vec[:, 0] if np.dot(vec[:, 0], centre - c) >= 0 else -vec[:, 0]
    r_rim = float(np.sum(w * np.linalg.norm(q - np.outer(q @ a, a), axis=1)) / w.sum())
    return centre, a, r_rim
