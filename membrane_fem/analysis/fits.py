"""Fits and extrapolations of measured times: power laws with standard errors, three-point
Richardson (observed order), two-mesh extrapolation at a given order and the value on another
mesh from the same law, band estimates over an order band, and the limit of a quantity over
time steps or tolerances.

Every extrapolation fits v(h) = v* + c h^p, h decreasing (a mesh resolution, a time step or a
tolerance).
"""

from __future__ import annotations

import numpy as np


def power_law(x: list[float], y: list[float]) -> dict | None:
    """Least-squares slope of log y against log x with its standard error."""
    if len(x) < 3:
        return None
    lx, ly = np.log(x), np.log(y)
    A = np.column_stack([lx, np.ones_like(lx)])
    coef, res, *_ = np.linalg.lstsq(A, ly, rcond=None)
    dof = len(x) - 2
    s2 = float(res[0]) / dof if dof > 0 and len(res) else 0.0
    cov = s2 * np.linalg.inv(A.T @ A)
    return {"exponent": float(coef[0]), "stderr": float(np.sqrt(cov[0, 0])),
            "prefactor": float(np.exp(coef[1])), "points": len(x)}


def fit_pairs(pts: list[tuple[float, float]]) -> dict | None:
    """t ~ Gamma^k through (Gamma, t) pairs (:func:`power_law`)."""
    return power_law([p[0] for p in pts], [p[1] for p in pts])


def richardson(h: list[float], v: list[float]) -> dict | None:
    """t* and p of v = t* + c h^p through three (h, v), h decreasing; None if not convergent."""
    if len(h) != 3 or any(x is None for x in v):
        return None
    d1, d2 = v[0] - v[1], v[1] - v[2]
    if d1 == 0 or d2 == 0 or (d1 > 0) != (d2 > 0) or abs(d2) >= abs(d1):
        return None
    # solve (h0^p - h1^p) / (h1^p - h2^p) = d1 / d2 for p by bisection (exact for h ratios unequal)
    def f(p: float) -> float:
        return (h[0] ** p - h[1] ** p) / (h[1] ** p - h[2] ** p) - d1 / d2

    lo, hi = 0.05, 12.0
    if f(lo) * f(hi) > 0:
        return None
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(lo) * f(mid) > 0 else (lo, mid)
    p = 0.5 * (lo + hi)
    c = d2 / (h[1] ** p - h[2] ** p)
    return {"order": p, "extrapolated": v[2] - c * h[2] ** p,
            "error_finest": c * h[2] ** p}


def two_mesh(h: list[float], v: list[float | None], order: float) -> float | None:
    """t* of v = t* + c h^order through the last two (h, v), h decreasing (None if missing)."""
    if len(h) < 2 or v[-1] is None or v[-2] is None:
        return None
    r = (h[-1] / h[-2]) ** order
    return v[-1] - (v[-2] - v[-1]) * r / (1 - r)


def at_mesh(h: list[float], v: list[float | None], order: float, h_new: float) -> float | None:
    """v at resolution ``h_new`` from v = t* + c h^order through the last two (h, v), h
    decreasing (None if missing). With the three-mesh order it is the three-point fit's value."""
    t_star = two_mesh(h, v, order)
    if t_star is None:
        return None
    return t_star + (v[-1] - t_star) * (h_new / h[-1]) ** order


def finer_h(h: float, vertices: int, target: int) -> float:
    """The resolution of a ``target``-vertex mesh, scaled from one of ``vertices`` with h
    (h ~ vertices^(-1/2))."""
    return h * (vertices / target) ** 0.5


def band_orders(band: tuple[float, float]) -> list[tuple[str, float]]:
    """The orders at which every band estimate is made: its low end, middle and high end."""
    lo, hi = band
    return [("low", lo), ("mid", 0.5 * (lo + hi)), ("high", hi)]


def band_bars(values: list) -> np.ndarray:
    """Error bars (below, above) of (Gamma, {low, mid, high}) points: mid to either end."""
    return np.array([[e["mid"] - min(e["low"], e["high"]) for _, e in values],
                     [max(e["low"], e["high"]) - e["mid"] for _, e in values]])


def converged(dts: list[float], values: list[float | None], order: float) -> dict:
    """v* and p of v(dt) = v* + c dt^p (``dts`` decreasing): Richardson through the three
    shortest steps, or the nominal ``order`` through two; ``{"why": ...}`` if neither applies."""
    if any(v is None for v in values[-3:]):
        return {"why": "missing in a fixed-step run"}
    if len(dts) >= 3:
        r = richardson(dts[-3:], values[-3:])
        if r is None:
            return {"why": "the three shortest steps do not converge (differences grow or "
                           "change sign)", "values": values[-3:]}
        return {"value": r["extrapolated"], "order": r["order"], "from": "three steps"}
    if len(dts) == 2:
        return {"value": two_mesh(dts, values, order), "order": order,
                "from": "two steps, nominal order"}
    return {"why": "needs two or more fixed-step runs"}


def against_limit(xs: list[float], values: list[float | None], order: float) -> dict:
    """:func:`converged` over ``xs`` (steps or tolerances, decreasing), with every value's
    relative error against the limit (``rel_err``) when there is one."""
    conv = converged(xs, values, order)
    if "value" in conv:
        conv["rel_err"] = [v / conv["value"] - 1.0 for v in values]
    return conv


def longest_within(dts: list[float], values: list[float], conv: dict, within: float) -> float:
    """The fixed step at which c dt^p (fitted through the shortest step) is ``within`` of v*."""
    err = abs(values[-1] / conv["value"] - 1.0)
    if err == 0.0:
        return dts[-1]
    return dts[-1] * (within / err) ** (1.0 / conv["order"])
