"""Measurements made with the DDG baseline: the forward-Euler stability limit of a shape and
linear mode rates from pairs of runs (``scripts/ddg_rates.py``, ``docs/ddg.md``)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import scipy.sparse.linalg as spla

from membrane_fem import spectral
from membrane_fem.ddg.model import DDGMembrane
from membrane_fem.ddg.timeloop import run_scene


def stability_limit(mem: DDGMembrane, *, tol: float = 1e-3, seed: int = 0) -> tuple[float, float]:
    """Forward-Euler stability limit dt_max = 2 / rho(J) of the current shape.

    J = dv/dX is the Jacobian of the velocity map (a constrained gradient flow: its eigenvalues
    are real and <= 0); its eigenvalue of largest modulus is found by ARPACK (``eigs``) with
    central finite-difference Jacobian-vector products (two solves each, cheap with the lagged
    LU). Plain power iteration converges too slowly here (the top of the spectrum is dense) and
    overestimated dt_max by ~2x for ``tension="vertex"``.

    Returns:
        (dt_max, rho).
    """
    x0 = mem.x.copy()
    eps = 1e-6 * mem.mean_edge_length()
    size = x0.size

    def jv(w: np.ndarray) -> np.ndarray:
        w = np.real(w).reshape(x0.shape)
        mem.x = x0 + eps * w
        vp = mem.velocity().v
        mem.x = x0 - eps * w
        vm = mem.velocity().v
        return ((vp - vm) / (2.0 * eps)).reshape(-1)

    v0 = np.random.default_rng(seed).standard_normal(size)
    try:
        op = spla.LinearOperator((size, size), matvec=jv, dtype=float)
        vals = spla.eigs(op, k=1, which="LM", tol=tol, v0=v0, ncv=24,
                         return_eigenvectors=False)
    finally:
        mem.x = x0
    rho = float(np.abs(vals).max())
    return 2.0 / rho, rho


def linear_mode_rate(l: int, vertices: int, dt: float, t_end: float, *, skip: float = 0.0,
                     m: int = 0, gamma: float = 0.0, amplitude: float = 1e-3,
                     tension: str = "face", dilatation: float = 0.0,
                     row_every: int = 1) -> tuple[float, dict[str, Any]]:
    """Linear rate of mode (l, m) from a +amplitude / -amplitude pair of runs.

    The gmsh sphere is not a discrete equilibrium: it relaxes by itself, and that motion has a
    Y_lm component of the order of 1e-4 (412 vertices), comparable to a small mode amplitude.
    Half the difference of the two runs' ``mode_amplitude`` cancels it and every even order in
    the amplitude (the O(eps) fitting bias of even l), leaving the linear response;
    ``spectral.fit_rate`` is applied to it for t >= skip.

    Returns:
        (rate, info) with info holding t, both amplitude series, wall seconds, steps.
    """
    series = {}
    tick = time.perf_counter()
    for sign in (1.0, -1.0):
        rows = run_scene({"gamma": gamma, "mesh.vertices": vertices, "initial.kind": "mode",
                          "initial.l": l, "initial.m": m, "initial.amplitude": sign * amplitude,
                          "time.dt": dt, "time.t_end": t_end, "ddg.tension": tension,
                          "ddg.dilatation": dilatation,
                          "ddg.row_every": row_every})
        series[sign] = rows
    wall = time.perf_counter() - tick
    t = np.array([r["t"] for r in series[1.0]])
    ap = np.array([r["mode_amplitude"] for r in series[1.0]])
    am = np.array([r["mode_amplitude"] for r in series[-1.0]])
    odd = 0.5 * (ap - am)
    sel = t >= skip - 1e-12
    rate = spectral.fit_rate(t[sel], odd[sel])
    res = max(abs(r["residual"]) / max(abs(r["D"]), 1e-300) for r in series[1.0])
    info = {"t": t, "plus": ap, "minus": am, "seconds": wall,
            "steps": int(series[1.0][-1]["step"]),
            "max_residual_over_D": res, "final_area_drift": series[1.0][-1]["area_drift"],
            "max_div": max(r["max_div"] for r in series[1.0])}
    return rate, info
