"""Least-squares shape spectra in real spherical harmonics (numpy/scipy, MPI-reduced).

The harmonics Y_lm (real, orthonormal) are those of :mod:`meshes.harmonics`, importable from here
too (``real_ylm``, ``real_sph_harm``, ``spherical_angles``, ``mode_index``). A shape is the
radius r(theta, phi) about a centre c, r = sum r_lm Y_lm; the coefficients are fitted by least
squares on the mesh vertices, every rank contributing its owned vertices to the normal equations.
"""

from __future__ import annotations

import numpy as np

from meshes.harmonics import mode_index, real_sph_harm, real_ylm, spherical_angles

__all__ = ["coefficient", "fit_coefficients", "fit_rate", "growth_rate_from_power",
           "growth_rate_theory", "linear_window", "mode_index", "power_spectrum",
           "real_sph_harm", "real_ylm", "spherical_angles"]


def fit_coefficients(points: np.ndarray, center: np.ndarray, lmax: int, comm=None) -> np.ndarray:
    """Least-squares r_lm (l <= lmax) of the radius about ``center`` at ``points``.

    Args:
        points: Owned vertex coordinates of this rank (each vertex on exactly one rank).
        center: Centre of the expansion (same on every rank).
        lmax: Highest degree fitted.
        comm: MPI communicator to sum the normal equations over (None: serial).

    Returns:
        Coefficients in :func:`mode_index` order.
    """
    r, theta, phi = spherical_angles(points, center)
    Y = real_sph_harm(lmax, theta, phi)
    G = Y.T @ Y
    rhs = Y.T @ r
    if comm is not None and comm.size > 1:
        from mpi4py import MPI

        G = comm.allreduce(G, op=MPI.SUM)
        rhs = comm.allreduce(rhs, op=MPI.SUM)
    return np.linalg.solve(G, rhs)


def power_spectrum(coeffs: np.ndarray, lmax: int) -> np.ndarray:
    """S(l) = sum_m r_lm^2 / (2 l + 1), l = 0..lmax."""
    out = np.zeros(lmax + 1)
    for i, (ll, _) in enumerate(mode_index(lmax)):
        out[ll] += coeffs[i] ** 2
    return out / (2 * np.arange(lmax + 1) + 1)


def coefficient(coeffs: np.ndarray, l: int, m: int) -> float:
    """The coefficient r_lm from a vector in :func:`mode_index` order."""
    return float(coeffs[l * l + l + m])


def viscous_drag(l: int | np.ndarray) -> np.ndarray:
    """zeta_l = 4 (l-1)(l+2) / (l(l+1)) (units mu): the surface-viscous drag of a normal rate of
    Y_lm under incompressibility (docs/formulation.md, "Linear theory")."""
    l = np.asarray(l, dtype=float)
    return 4.0 * (l - 1.0) * (l + 2.0) / (l * (l + 1.0))


def growth_rate_theory(l: int | np.ndarray, gamma: float,
                       permeability: float = np.inf) -> np.ndarray:
    """Linear growth rate sigma_l = l(l+1)/4 (8 pi Gamma - l(l+1)/2) in units 1/t_c; with a
    finite permeability L_p the drag zeta_l gains 1/L_p: sigma_l zeta_l / (zeta_l + 1/L_p)."""
    x = np.asarray(l, dtype=float) * (np.asarray(l, dtype=float) + 1.0)
    sigma = x / 4.0 * (8.0 * np.pi * gamma - x / 2.0)
    if not np.isfinite(permeability):
        return sigma
    zeta = viscous_drag(l)
    return sigma * zeta / (zeta + 1.0 / permeability)


def fastest_rate(gamma: float, permeability: float = np.inf, lmax: int = 80
                 ) -> tuple[float, int]:
    """The fastest linear rate max_l sigma_l(Gamma, L_p), 2 <= l < lmax, and its degree."""
    return max((float(growth_rate_theory(l, gamma, permeability)), l) for l in range(2, lmax))


def fit_rate(t: np.ndarray, amplitude: np.ndarray) -> float:
    """Exponential rate of |amplitude|(t) by a linear least-squares fit of its logarithm."""
    return float(np.polyfit(np.asarray(t), np.log(np.abs(np.asarray(amplitude))), 1)[0])


def linear_window(t: np.ndarray, y: np.ndarray, *, tol: float = 0.002,
                  min_points: int = 5) -> tuple[int, int]:
    """The longest run of samples [i, j) over which y(t) is a straight line.

    "Straight" means the RMS deviation from the least-squares line is at most ``tol`` (for
    y = log S: a relative deviation of ~``tol``). It finds the linear-growth window of a
    mode's power: before it the mesh-scale transient, after it nonlinear saturation. O(n^2) fits
    from running sums.

    Returns:
        (i, j): the window's first index and one past its last.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = len(t)
    if n < min_points:
        raise ValueError(f"need at least {min_points} samples, got {n}")
    c = [np.concatenate([[0.0], np.cumsum(v)]) for v in (np.ones(n), t, y, t * t, t * y, y * y)]
    best = (0, min_points)
    for i in range(n - min_points + 1):
        j = np.arange(i + min_points, n + 1)
        m, st, sy, stt, sty, syy = (ci[j] - ci[i] for ci in c)
        vt = stt - st * st / m
        cov = sty - st * sy / m
        vy = syy - sy * sy / m
        ssr = np.maximum(vy - cov * cov / np.maximum(vt, 1e-300), 0.0)
        ok = np.flatnonzero(np.sqrt(ssr / m) <= tol)
        if len(ok) and j[ok[-1]] - i > best[1] - best[0]:
            best = (i, int(j[ok[-1]]))
    return best


def growth_rate_from_power(t: np.ndarray, S: np.ndarray, **window) -> tuple[float, int, int]:
    """Growth rate sigma of a degree from its power S(t) ~ exp(2 sigma t): half the slope of
    log S over the automatically chosen linear window; returns (sigma, i, j)."""
    logS = np.log(np.asarray(S, dtype=float))
    i, j = linear_window(t, logS, **window)
    slope = np.polyfit(np.asarray(t, dtype=float)[i:j], logS[i:j], 1)[0]
    return 0.5 * float(slope), i, j
