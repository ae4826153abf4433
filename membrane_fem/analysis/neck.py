"""The neck of an invaginated shape: its radius on one frame, over a run's frames, and the
times read from that series (t_cup, the end of smoothing; t_f, the end of folding; the times
the final narrowing passes given radii)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from membrane_fem.analysis.series import frame_files
from membrane_fem.analysis.surface import (
    _line_hits,
    _rim_of,
    flat_surface,
    moment_spread,
    rim,
    symmetry_axis,
    volume_centroid,
)

#: :func:`cup_time`: largest relative spread of the two perpendicular principal moments of an
#: axisymmetric cup. The meshed spheres have 0.003 (800 vertices); the Gamma = 0.75 and 1 cups
#: of docs/analysis.md reach 0.016 - 0.018 and then settle at 0.008.
CUP_SPREAD = 0.02


def neck_radius(x: np.ndarray, cells: np.ndarray | None = None, *,
                bin_width: float | None = None,
                method: str = "surface") -> dict[str, float] | None:
    """Radius of the neck of an invaginated (cup or stomatocyte) shape.

    With the mesh's ``cells`` (what runs and :func:`neck_series` use), two methods:

    - ``"surface"`` (the default; :func:`_neck_on_surface`): everything is
      measured on the surface itself (the flat triangulation through all nodes), not on its
      nodes, so a remesh of the same shape does not move the result: the rim is the zero level
      set of n . (x - c) (c the volume centroid), the axis the normal of its best-fit plane, and
      the neck the first local minimum of the distance from the axis to the surface, walking
      downhill from the rim's plane.
    - ``"nodes"`` (:func:`_neck_at_rim`): the rim is the loop of mesh edges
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
    return _neck_on_axis(x, bin_width)


def _neck_on_axis(x: np.ndarray, bin_width: float) -> dict[str, float] | None:
    """The points-only case of :func:`neck_radius`: r(z) about the symmetry axis in bins of
    ``bin_width``, walked from the open end to its first local minimum."""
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
    point = _saddle(dist, centre, a, s[i - 1], s[i + 1], 2.0 * h / samples_per_h)
    return {"r_neck": float(dist(point[None])[0]), "z_neck": z_rim + float((point - centre) @ a),
            "r_mouth": r_rim}


def _saddle(dist, centre: np.ndarray, a: np.ndarray, lo: float, hi: float,
            reach: float) -> np.ndarray:
    """The neck point of :func:`_neck_on_surface`, from the bracket [lo, hi] of the minimum of
    ``dist`` (the distance to the surface) along the line centre + s a.

    The neck is a saddle of the distance to the surface: least along the channel, largest
    across it. The rim's centre is off the channel's centre by O(h^2) and more on a coarse
    mesh, and an off-centre point is nearer one wall, so the minimum along the line is refined
    (three nested grids) and the point then moved across the channel to where the distance
    is largest (three nested grids in the plane), twice; the second pass searches within
    ``reach`` of the first along the axis.
    """
    def dist_from(origin: np.ndarray, ss: np.ndarray) -> np.ndarray:
        return dist(origin + np.outer(ss, a))

    u = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    origin = centre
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
        lo, hi = shift - reach, shift + reach
    return point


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


#: The neck radius (units R) from which the closing time t_f - t_0.3 is counted.
CLOSING_FROM = 0.3


def neck_radii(series: dict) -> np.ndarray:
    """A neck series' radii as floats, NaN where a frame has no neck (None in the JSON)."""
    return np.array([np.nan if v is None else v for v in series["r_neck"]], dtype=float)


def final_narrowing(t: np.ndarray, r: np.ndarray, t_end: float, r0: float) -> int | None:
    """Index of the first frame of the last stretch up to ``t_end`` in which every frame has a
    neck of at most ``r0`` (None if the frame at ``t_end`` is wider)."""
    before = np.flatnonzero(t <= t_end)
    wide = before[~(r[before] <= r0)]  # wider than r0, or no neck
    k = wide[-1] + 1 if len(wide) else before[0]
    return None if k > before[-1] or not r[k] <= r0 else int(k)


def closing_start(necks: dict, t_f: float | None, r0: float = CLOSING_FROM) -> float | None:
    """The first frame of the last stretch before t_f in which every frame has a neck of at
    most ``r0``."""
    if t_f is None:
        return None
    k = final_narrowing(necks["t"], necks["r_neck"], t_f, r0)
    return None if k is None else float(necks["t"][k])


def crossing(run: dict, r0: float) -> float | None:
    """The time the neck's final narrowing passes ``r0`` (None: it never gets below ``r0``), for
    a run summary of :mod:`membrane_fem.figures.folding` (``t_f`` and the ``neck`` series).

    The final narrowing is the last stretch before t_f, or before the last frame for a run that
    has not reached t_f (one still running, or stopped: its crossings so far); the time is
    interpolated linearly between the two frames around the crossing."""
    t, r = np.array(run["neck"]["t"]), neck_radii(run["neck"])
    k = final_narrowing(t, r, t[-1] if run["t_f"] is None else run["t_f"], r0)
    if k is None:
        return None
    if k == 0 or not np.isfinite(r[k - 1]):
        return float(t[k])
    return float(np.interp(r0, [r[k], r[k - 1]], [t[k], t[k - 1]]))
