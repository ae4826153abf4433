"""Regimes of a collapse run from its time series: buckling, smoothing, folding.

Definitions (docs/analysis.md):

- ``t_b`` (end of buckling): the first time a face is flagged for contact, i.e. two sheets come
  within ``contact.flag_distance`` of each other (``contact_flagged > 0``); the paper's "duration
  of membrane collapse prior to self-contact".
- ``t_s`` (end of smoothing): after the peak of E_b (which follows t_b), the first time from
  which the bending power |dE_b/dt| (running median over ``window`` rows) stays below
  ``fraction`` of its largest value after that peak until the end of the run (for at least
  ``window`` rows). Smoothing releases the stored bending energy in spikes; in
  folding E_b decays slowly. None if the run ends before that.
- ``t_cup`` (end of smoothing, shape detector): the first frame after the most asymmetric one
  since t_b at which the shape is an axisymmetric cup, i.e. the two principal moments
  perpendicular to the symmetry axis differ by at most ``CUP_SPREAD`` (2%) of their mean (the
  paper: "at the end of the smoothing stage, the membrane approaches an axisymmetric cup").
- the power budget's closure: max |residual| / max D over the run; its integral form (the
  energies' changes against their integrated rates) in :func:`budget_integral`.

Units: time in t_c, energies in kappa_b, powers in kappa_b / t_c.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

#: :func:`cup_time`: largest relative spread of the two perpendicular principal moments of an
#: axisymmetric cup. The meshed spheres have 0.003 (800 vertices); the Gamma = 0.75 and 1 cups
#: of docs/analysis.md reach 0.016 - 0.018 and then settle at 0.008.
CUP_SPREAD = 0.02


def read_timeseries(folder: str | Path) -> dict[str, np.ndarray]:
    """The columns of ``timeseries.csv`` in a run folder (or the CSV itself) as float arrays."""
    path = Path(folder)
    if path.is_dir():
        path = path / "timeseries.csv"
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no rows")
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def running_median(y: np.ndarray, window: int) -> np.ndarray:
    """Centred running median (the window shrinks at the ends)."""
    h = max(int(window) // 2, 0)
    return np.array([np.median(y[max(i - h, 0): i + h + 1]) for i in range(len(y))])


def buckling_time(ts: dict[str, np.ndarray]) -> float | None:
    """t_b: the first time a face is flagged for contact (None: no contact in the run)."""
    if "contact_flagged" not in ts:
        return None
    hit = np.flatnonzero(ts["contact_flagged"] > 0)
    return float(ts["t"][hit[0]]) if len(hit) else None


def smoothing_end(ts: dict[str, np.ndarray], *, fraction: float = 0.05,
                  window: int = 9) -> float | None:
    """t_s: from the E_b peak after t_b on, the first time after which the running-median
    bending power stays below ``fraction`` of its maximum after the peak (None: not reached)."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    tb = buckling_time(ts)
    if tb is None:
        return None
    t = ts["t"]
    after = t >= tb
    power = running_median(np.abs(ts["dE_b"]), window)
    start = np.flatnonzero(after)[0] + int(np.argmax(ts["E_b"][after]))
    top = power[start:].max()
    above = np.flatnonzero(power[start:] > fraction * top)
    if len(above) == 0:
        return float(t[start])
    last = start + above[-1]
    if last + window >= len(t):
        return None  # still above at the end of the run (or only just below)
    return float(t[last + 1])


def budget_closure(ts: dict[str, np.ndarray]) -> float:
    """max |D + dE_b + dE_p + dE_c - area_power| / max D over the run."""
    return float(np.abs(ts["residual"]).max() / np.abs(ts["D"]).max())


def budget_integral(ts: dict[str, np.ndarray], t0: float | None = None,
                    t1: float | None = None, *, rule: str = "trapezoid") -> dict[str, float]:
    """The power budget in integral form over the rows with t0 <= t <= t1 (default: all).

    The residual of :func:`budget_closure` checks the powers of each row at its own shape. This
    checks the energies themselves: for each of E_b, E_p, E_c the change between the first and
    the last row minus the trapezoidal integral of its rate (``jump_b``, ``jump_p``,
    ``jump_c``). A change that no power accounts for comes from what happens between the rows:
    the contact model changing (a pair crossing r_c, a face changing its subdivision level), a
    redistribution or remeshing pass, or the time error of the integral (O(dt^2) for a
    second-order scheme). ``unaccounted`` = dF + int D dt - int area_power dt, the energy the
    run gained beyond the dissipation (0 for an exact balance), and ``unaccounted_fraction``
    that over int D dt.

    ``rule``: how a rate column is integrated between rows. ``"trapezoid"`` (second order on a
    smooth run) or ``"left"`` (each row's powers over its own step, first order). They differ
    where a row's powers are those of a state the step did not reach smoothly: after a
    redistribution or remeshing pass that excites a stiff transient, the trapezoid spreads the
    transient's first power over the preceding (possibly long) step.
    """
    if rule not in ("trapezoid", "left"):
        raise ValueError(f"rule must be 'trapezoid' or 'left', got {rule!r}")
    t = ts["t"]
    sel = np.ones(len(t), dtype=bool)
    if t0 is not None:
        sel &= t >= t0 - 1e-12
    if t1 is not None:
        sel &= t <= t1 + 1e-12
    if sel.sum() < 2:
        raise ValueError(f"fewer than two rows in [{t0}, {t1}]")

    def integral(y: np.ndarray) -> float:
        y = y[sel]
        at = y[:-1] if rule == "left" else 0.5 * (y[1:] + y[:-1])
        return float(np.sum(at * np.diff(t[sel])))

    out: dict[str, float] = {"t0": float(t[sel][0]), "t1": float(t[sel][-1]),
                             "rows": int(sel.sum())}
    df = 0.0
    for k in ("b", "p", "c"):
        e = ts[f"E_{k}"][sel]
        change = float(e[-1] - e[0])
        df += change
        out[f"change_{k}"] = change
        out[f"jump_{k}"] = change - integral(ts[f"dE_{k}"])
    out["int_D"] = integral(ts["D"])
    out["int_area_power"] = integral(ts["area_power"])
    out["change_F"] = df
    out["unaccounted"] = df + out["int_D"] - out["int_area_power"]
    out["unaccounted_fraction"] = out["unaccounted"] / out["int_D"] if out["int_D"] else 0.0
    return out


def regimes(ts: dict[str, np.ndarray], **smoothing) -> dict[str, float | None]:
    """t_b, t_s and the smoothing duration t_s - t_b (None where not reached)."""
    tb = buckling_time(ts)
    ts_end = smoothing_end(ts, **smoothing)
    return {"t_b": tb, "t_s_end": ts_end,
            "smoothing_duration": None if tb is None or ts_end is None else ts_end - tb,
            "t_last": float(ts["t"][-1])}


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


def neck_radius(x: np.ndarray, cells: np.ndarray | None = None, *,
                bin_width: float | None = None,
                method: str = "surface") -> dict[str, float] | None:
    """Radius of the neck of an invaginated (cup or stomatocyte) shape.

    With the mesh's ``cells`` (what runs and :func:`neck_series` use), two methods:

    - ``"surface"`` (the default since session 14; :func:`_neck_on_surface`): everything is
      measured on the surface itself (the flat triangulation through all nodes), not on its
      nodes, so a remesh of the same shape does not move the result: the rim is the zero level
      set of n . (x - c) (c the volume centroid), the axis the normal of its best-fit plane, and
      the neck the first local minimum of the distance from the axis to the surface, walking
      downhill from the rim's plane.
    - ``"nodes"`` (sessions 10-13; :func:`_neck_at_rim`): the rim is the loop of mesh edges
      between corner triangles of opposite sign of n . (x_f - c) (:func:`rim`), and r(z) is the
      least distance of a node to the rim's axis in bins of height, walked downhill from the rim's
      plane. Both the loop and the bins follow the mesh, so a remesh moves the result by up to a
      quarter of the mesh size (docs/analysis.md, "Neck detector").

    Without ``cells`` (points only): about the symmetry axis (:func:`symmetry_axis`), the nodes
    are binned by height z (bins of ``bin_width``, default twice the mean nearest-node distance)
    and r(z) is the least distance of a node to the axis in each bin. A closed end of the shape
    crosses the axis (r ~ 0 in its end bin); an open end (the mouth of the invagination) does
    not. From the open end inward, r(z) falls through the mouth and the neck and rises again in
    the inner compartment: the neck radius is the first local minimum of r(z), or the mouth's r
    if r only falls (an open cup).

    Returns:
        None if no neck or mouth is found (a sphere; a discocyte without cells; a rim that is not
        near-planar); else ``{"r_neck", "z_neck", "r_mouth"}`` in the units of ``x`` (z measured
        from the centroid along the axis, toward the open end; with ``cells``, r_mouth is the
        rim's mean radius, and an open cup, with no neck below its rim, reports it as r_neck).
    """
    from scipy.spatial import cKDTree

    if method not in ("surface", "nodes"):
        raise ValueError(f"neck_radius: method must be 'surface' or 'nodes', got {method!r}")
    x = np.asarray(x, dtype=float)
    if cells is not None and method == "surface":
        return _neck_on_surface(x, cells)
    if bin_width is None:
        d, _ = cKDTree(x).query(x, k=2)
        bin_width = 2.0 * float(np.mean(d[:, 1]))
    if cells is not None:
        return _neck_at_rim(x, cells, bin_width)
    c, a = symmetry_axis(x)
    z = (x - c) @ a
    rho = np.linalg.norm((x - c) - z[:, None] * a, axis=1)
    edges = np.arange(z.min(), z.max() + bin_width, bin_width)
    idx = np.clip(np.digitize(z, edges) - 1, 0, len(edges) - 2)
    nb = len(edges) - 1
    r = np.full(nb, np.inf)
    np.minimum.at(r, idx, rho)
    zc = 0.5 * (edges[:-1] + edges[1:])
    good = np.isfinite(r)
    r, zc = r[good], zc[good]
    closed = r < 1.5 * bin_width  # the surface crosses the axis in this bin
    ends = []
    if not closed[-1]:
        ends.append((1.0, r[::-1], zc[::-1], closed[::-1]))
    if not closed[0]:
        ends.append((-1.0, r, zc, closed))
    if len(ends) != 1:  # both ends closed (sphere) or both open (discocyte, ring): no mouth
        return None
    best = None
    for sign, rr, zz, cl in ends:
        k = 0
        while k + 1 < len(rr) and not cl[k + 1] and rr[k + 1] <= rr[k]:
            k += 1
        if k + 1 >= len(rr) or cl[k + 1]:
            k = 0  # r only falls into a closed bottom: an open cup, its mouth is the neck
        out = {"r_neck": float(rr[k]), "z_neck": float(sign * zz[k]), "r_mouth": float(rr[0])}
        if best is None or out["r_neck"] < best["r_neck"]:
            best = out
    return best


def flat_surface(x: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The flat triangulation through all nodes of a mesh: the four sub-triangles of each P2
    cell (m, 6), or the triangles themselves (m, 3); returned as compact (V, F), unused nodes
    dropped. Its chord error to the curved P2 surface is O(h^2), a quarter of the corner
    triangles'."""
    from membrane_fem.remesh import split_p2

    cells = np.asarray(cells)
    tri = split_p2(cells) if cells.shape[1] == 6 else cells[:, :3]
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


def _neck_on_surface(x: np.ndarray, cells: np.ndarray, *, planarity: float = 0.35,
                     samples_per_h: int = 10) -> dict[str, float] | None:
    """The ``"surface"`` method of :func:`neck_radius`.

    1. The rim, its centre and the axis a (:func:`surface_rim`).
    2. d(s), the distance from the point centre + s a to the surface, is sampled every
       h / ``samples_per_h`` (h the mean edge of the flat triangulation) between the axis's
       nearest crossings of the surface on either side of the rim's plane.
    3. From s = 0, d is walked downhill to its first local minimum: the neck. The neck is a
       saddle of the distance to the surface (least along the channel, largest across it), so
       the point is refined twice in turn along the axis (least distance) and across it (largest
       distance, in the plane normal to a); its distance to the surface is r_neck. An
       off-centre axis would otherwise read the distance to the nearer wall. If the walk ends
       at a crossing (an open cup or a dimple, whose bottom the axis meets) there is no neck
       below the rim, and the rim's mean radius is reported.
    """
    import gpytoolbox

    V, F = flat_surface(x, cells)
    c = volume_centroid(V, F)
    found = _rim_of(V, F, c, planarity)
    if found is None:
        return None
    centre, a, r_rim = found
    z_rim = float((centre - c) @ a)
    hits = _line_hits(V, F, centre, a)
    reach = 2.0 * float(np.linalg.norm(V - c, axis=1).max())
    s_in = float(hits[hits < 0].max()) if np.any(hits < 0) else -reach
    s_out = float(hits[hits > 0].min()) if np.any(hits > 0) else reach
    corners = V[F]
    h = float(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).mean())
    n = int(np.clip(np.ceil((s_out - s_in) * samples_per_h / h), 20, 5000))
    s = np.linspace(s_in, s_out, n + 1)

    if hasattr(gpytoolbox, "squared_distance_precompute"):  # one AABB tree for every query
        tree = gpytoolbox.squared_distance_precompute(V, F.astype(np.int32))

        def dist(points: np.ndarray) -> np.ndarray:
            return np.sqrt(np.asarray(tree.squared_distance(points)[0], dtype=float).ravel())
    else:
        def dist(points: np.ndarray) -> np.ndarray:
            d2 = gpytoolbox.squared_distance(points, V, F=F, use_cpp=True)[0]
            return np.sqrt(np.asarray(d2, dtype=float))

    def dist_from(origin: np.ndarray, ss: np.ndarray) -> np.ndarray:
        return dist(origin + np.outer(ss, a))

    d = dist_from(centre, s)
    i = int(np.argmin(np.abs(s)))
    while True:  # downhill to the first local minimum
        lower = [j for j in (i - 1, i + 1) if 0 <= j <= n and d[j] < d[i]]
        if not lower:
            break
        i = min(lower, key=lambda j: d[j])
    if i in (0, n):  # the walk met a crossing (or left the shape): no neck below the rim
        return {"r_neck": r_rim, "z_neck": z_rim, "r_mouth": r_rim}
    # The neck is a saddle of the distance to the surface: least along the channel, largest
    # across it. The rim's centre is off the channel's centre by O(h^2) and more on a coarse
    # mesh, and an off-centre point is nearer one wall, so the minimum along the line is refined
    # (three nested grids) and the point then moved across the channel to where the distance
    # is largest (three nested grids in the plane), twice.
    u = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    origin, lo, hi = centre, s[i - 1], s[i + 1]
    grid = np.linspace(-1.0, 1.0, 17)
    gu, gv = (g.ravel() for g in np.meshgrid(grid, grid))
    for _ in range(2):
        for _ in range(3):  # along the line: each pass narrows the bracket 32-fold
            ss = np.linspace(lo, hi, 65)
            dd = dist_from(origin, ss)
            k = int(np.clip(np.argmin(dd), 1, 63))
            lo, hi = ss[k - 1], ss[k + 1]
        point = origin + ss[np.argmin(dd)] * a
        width = 0.5 * float(dd.min())
        for _ in range(3):  # across: each pass narrows the square 4-fold
            trial = point + width * (np.outer(gu, u) + np.outer(gv, v))
            point = trial[int(np.argmax(dist(trial)))]
            width *= 0.25
        shift = ((point - centre) @ a)
        origin = point - shift * a
        lo, hi = shift - 2.0 * h / samples_per_h, shift + 2.0 * h / samples_per_h
    return {"r_neck": float(dist(point[None])[0]), "z_neck": z_rim + float((point - centre) @ a),
            "r_mouth": r_rim}


def _axis_crossings(x: np.ndarray, cells: np.ndarray, origin: np.ndarray, a: np.ndarray,
                    s_lo: float, s_hi: float) -> int:
    """How many corner triangles the line origin + s a crosses with s in [s_lo, s_hi]."""
    s = _line_hits(x, np.asarray(cells)[:, :3], origin, a)
    return int(np.count_nonzero((s >= s_lo) & (s <= s_hi)))


def _neck_at_rim(x: np.ndarray, cells: np.ndarray, bin_width: float,
                 max_bins: int = 6) -> dict[str, float] | None:
    found = rim(x, cells)
    if found is None:
        return None
    centre, a, r_rim = found
    z = (x - centre) @ a
    rho = np.linalg.norm((x - centre) - z[:, None] * a, axis=1)
    k = np.floor(z / bin_width).astype(int)
    lo = -max_bins - 1
    sel = (k >= lo) & (k <= max_bins)
    r = np.full(2 * max_bins + 2, np.inf)
    np.minimum.at(r, k[sel] - lo, rho[sel])
    i0 = i = -lo  # the bin of the rim's plane (z in [0, bin_width))
    while True:  # downhill to the first local minimum of r(z)
        nb = [j for j in (i - 1, i + 1) if 0 <= j < len(r) and r[j] < r[i]]
        if not nb:
            break
        i = min(nb, key=lambda j: r[j])
        if i in (0, len(r) - 1):
            break
    # a neck is a hole: the axis must not cross the surface between the rim and the minimum
    # (the bottom of an open cup or a dimple, where r(z) also falls to ~0, does)
    z_lo, z_hi = min(0.0, (i + lo) * bin_width), max(bin_width, (i + lo + 1) * bin_width)
    if (i in (0, len(r) - 1) or not np.isfinite(r[i])
            or _axis_crossings(x, cells, centre, a, z_lo - bin_width, z_hi + bin_width)):
        i = i0  # no neck below the rim: an open cup, whose rim is its narrowest opening
    if not np.isfinite(r[i]):
        return None
    c = x[np.unique(np.asarray(cells)[:, :3])].mean(axis=0)
    z_neck = float((centre - c) @ a + (i + lo + 0.5) * bin_width)
    return {"r_neck": float(r[i]), "z_neck": z_neck, "r_mouth": r_rim}


def frame_neck(x: np.ndarray, cells: np.ndarray, *,
               method: str = "surface") -> tuple[float, float]:
    """One frame's neck radius (NaN if :func:`neck_radius` finds none; ``method`` as there) and
    mesh resolution h, the mean edge length of its corner triangles: the two numbers the t_f
    detector compares."""
    neck = neck_radius(x, cells if cells.shape[0] > 1 else None, method=method)
    corners = x[cells[:, :3]]
    edges = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2)
    return (np.nan if neck is None else neck["r_neck"]), float(edges.mean())


def frame_files(folder: str | Path) -> list[Path]:
    """The snapshot files ``frames/NNNN.npz`` of a run folder, in order. Where the folder has a
    ``frames.csv``, only the frames it lists (a resume truncates it to its checkpoint; files
    beyond it are from the run's abandoned future)."""
    files = sorted((Path(folder) / "frames").glob("[0-9]*.npz"))
    listed = Path(folder) / "frames.csv"
    if listed.exists():
        with open(listed) as f:
            files = files[: max(sum(1 for _ in f) - 1, 0)]
    return files


def neck_series(folder: str | Path, frames: int | None = None, *,
                method: str = "surface") -> dict[str, np.ndarray]:
    """Neck radius of every frame of a run (``frames/NNNN.npz``, the first ``frames`` only if
    given; ``method`` as in :func:`neck_radius`): arrays ``t``, ``r_neck`` (NaN where
    :func:`neck_radius` finds no neck), ``h``, the mean edge length of the frame's corner
    triangles (the mesh resolution), and ``spread``; the frames are those of
    :func:`frame_files`."""
    files = frame_files(folder)[:frames]
    t, r, h, spread = [], [], [], []
    for f in files:
        with np.load(f) as d:
            x, cells, tt = d["x"], d["cells"], float(d["t"])
        rn, hh = frame_neck(x, cells, method=method)
        t.append(tt)
        r.append(rn)
        h.append(hh)
        spread.append(moment_spread(x))
    return {"t": np.array(t), "r_neck": np.array(r), "h": np.array(h),
            "spread": np.array(spread)}


def cup_time(necks: dict[str, np.ndarray], t_b: float | None, *,
             spread: float = CUP_SPREAD) -> float | None:
    """The shape detector of the end of smoothing: the first frame after the most asymmetric
    frame since first contact ``t_b`` whose :func:`moment_spread` is at most ``spread`` (the
    axisymmetric cup; None: not reached, or no contact). The frames just after t_b do not count:
    a finely wrinkled collapse (Gamma >~ 2) keeps nearly isotropic moments until it folds."""
    if t_b is None:
        return None
    after = np.flatnonzero(necks["t"] > t_b)
    if len(after) == 0:
        return None
    peak = after[0] + int(np.argmax(necks["spread"][after]))
    hit = peak + np.flatnonzero(necks["spread"][peak:] <= spread)
    return float(necks["t"][hit[0]]) if len(hit) else None


def folding_time(necks: dict[str, np.ndarray], *, resolution: float = 1.0,
                 after: float | None = None, narrowing: int = 3,
                 interpolate: bool = False) -> float | None:
    """t_f: the first frame time after ``after`` at which the neck radius is at most
    ``resolution`` times the mesh resolution h, and has not widened over the last ``narrowing``
    frames (all with a neck). None: not reached in the run.

    ``interpolate``: instead of that frame's time, the time at which r_neck - resolution h
    crosses zero on the line through that frame and the one before it. A frame interval is
    ``output.every`` steps, which under error control can be 4% of t_f (docs/analysis.md);
    the crossing is known to the neck's curvature in time over one interval.

    ``after`` is the end of smoothing (``scripts/sweep.py collect`` passes t_cup, else t_s, else
    t_b): the folding regime comes after it, and a wrinkled collapse can show a short-lived
    narrow "neck" between two dents. The narrowing condition rejects such one-frame necks too.
    """
    t, r, h = necks["t"], necks["r_neck"], necks["h"]
    for k in np.flatnonzero(r <= resolution * h):
        if after is not None and t[k] <= after:
            continue
        last = r[max(0, k - narrowing + 1): k + 1]
        if len(last) == narrowing and np.all(np.isfinite(last)) and np.all(np.diff(last) <= 0):
            if not interpolate or k == 0:
                return float(t[k])
            g0, g1 = r[k - 1] - resolution * h[k - 1], r[k] - resolution * h[k]
            return float(t[k] if g0 <= g1 else t[k - 1] + (t[k] - t[k - 1]) * g0 / (g0 - g1))
    return None
