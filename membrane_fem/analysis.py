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
- the power budget's closure: max |residual| / max D over the run.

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


def neck_radius(x: np.ndarray, *, bin_width: float | None = None) -> dict[str, float] | None:
    """Radius of the neck of an invaginated (cup or stomatocyte) shape from its nodes.

    About the symmetry axis (:func:`symmetry_axis`), the nodes are binned by height z (bins of
    ``bin_width``, default twice the mean nearest-node distance) and r(z) is the least distance
    of a node to the axis in each bin. A closed end of the shape crosses the axis (r ~ 0 in its
    end bin); an open end (the mouth of the invagination) does not. From the open end inward,
    r(z) falls through the mouth and the neck and rises again in the inner compartment: the neck
    radius is the first local minimum of r(z), or the mouth's r if r only falls (an open cup).

    Returns:
        None unless exactly one end is open (a sphere has none, a discocyte two), else
        ``{"r_neck", "z_neck", "r_mouth"}`` in the units of ``x`` (z measured from the centroid
        along the axis, toward the open end).
    """
    from scipy.spatial import cKDTree

    x = np.asarray(x, dtype=float)
    c, a = symmetry_axis(x)
    z = (x - c) @ a
    rho = np.linalg.norm((x - c) - z[:, None] * a, axis=1)
    if bin_width is None:
        d, _ = cKDTree(x).query(x, k=2)
        bin_width = 2.0 * float(np.mean(d[:, 1]))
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


def neck_series(folder: str | Path) -> dict[str, np.ndarray]:
    """Neck radius of every frame of a run (``frames/NNNN.npz``): arrays ``t``, ``r_neck``
    (NaN where :func:`neck_radius` finds no single open end) and ``h``, the mean edge length of
    the frame's corner triangles (the mesh resolution)."""
    files = sorted((Path(folder) / "frames").glob("[0-9]*.npz"))
    t, r, h, spread = [], [], [], []
    for f in files:
        with np.load(f) as d:
            x, cells, tt = d["x"], d["cells"], float(d["t"])
        neck = neck_radius(x)
        corners = x[cells[:, :3]]
        edges = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2)
        t.append(tt)
        r.append(np.nan if neck is None else neck["r_neck"])
        h.append(float(edges.mean()))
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


def folding_time(necks: dict[str, np.ndarray], *, resolution: float = 1.0) -> float | None:
    """t_f: the first frame time at which the neck radius is at most ``resolution`` times the
    mesh resolution h (None: not reached in the run)."""
    hit = np.flatnonzero(necks["r_neck"] <= resolution * necks["h"])
    return float(necks["t"][hit[0]]) if len(hit) else None
