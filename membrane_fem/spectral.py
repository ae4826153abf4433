"""Real spherical harmonics and least-squares shape spectra (numpy/scipy, MPI-reduced).

Real orthonormal harmonics on the unit sphere (int Y_lm Y_l'm' dOmega = delta):
    Y_l0 = Y_l^0,  Y_lm = sqrt(2) (-1)^m Re Y_l^m (m > 0), Y_lm = sqrt(2) (-1)^m Im Y_l^|m| (m < 0),
with the complex Y_l^m of ``scipy.special.sph_harm_y`` (theta polar, phi azimuth). A shape is the
radius r(theta, phi) about a centre c, r = sum r_lm Y_lm; the coefficients are fitted by least
squares on the mesh vertices, every rank contributing its owned vertices to the normal equations.
"""

from __future__ import annotations

import numpy as np
from scipy.special import sph_harm_y


def mode_index(lmax: int) -> list[tuple[int, int]]:
    """(l, m) of each column of :func:`real_sph_harm`, l = 0..lmax, m = -l..l."""
    return [(ll, mm) for ll in range(lmax + 1) for mm in range(-ll, ll + 1)]


def real_ylm(l: int, m: int, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Real orthonormal Y_lm at polar angle ``theta`` and azimuth ``phi``."""
    if m == 0:
        return np.real(sph_harm_y(l, 0, theta, phi))
    y = sph_harm_y(l, abs(m), theta, phi)
    sign = (-1.0) ** abs(m) * np.sqrt(2.0)
    return sign * (np.real(y) if m > 0 else np.imag(y))


def real_sph_harm(lmax: int, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Matrix of all real Y_lm up to ``lmax`` at the given angles, shape (npts, (lmax+1)^2).

    Fully normalised associated Legendre functions by the standard three-term recurrence in l at
    fixed m (stable to high degree), times cos(m phi) / sin(|m| phi); the same functions as
    :func:`real_ylm` (tested against it), ~100x faster than one scipy call per mode.
    """
    theta = np.asarray(theta, dtype=float)
    phi = np.asarray(phi, dtype=float)
    x, s = np.cos(theta), np.sin(theta)
    out = np.empty(((lmax + 1) ** 2,) + theta.shape)  # mode-major: contiguous rows
    pmm = np.full(theta.shape, 1.0 / np.sqrt(4.0 * np.pi))  # p_00
    for m in range(lmax + 1):
        if m > 0:
            pmm = np.sqrt((2.0 * m + 1.0) / (2.0 * m)) * s * pmm
        if m == 0:
            cos_m, sin_m = 1.0, None
        else:
            cos_m, sin_m = np.sqrt(2.0) * np.cos(m * phi), np.sqrt(2.0) * np.sin(m * phi)
        p_prev, p = None, pmm
        for l in range(m, lmax + 1):
            if l == m + 1:
                p_prev, p = p, np.sqrt(2.0 * m + 3.0) * x * pmm
            elif l > m + 1:
                a = np.sqrt((4.0 * l * l - 1.0) / (l * l - m * m))
                b = np.sqrt(((l - 1.0) ** 2 - m * m) / (4.0 * (l - 1.0) ** 2 - 1.0))
                p_prev, p = p, a * (x * p - b * p_prev)
            base = l * l + l
            out[base + m] = p * cos_m
            if m > 0:
                out[base - m] = p * sin_m
    return np.moveaxis(out, 0, -1)


def spherical_angles(points: np.ndarray, center: np.ndarray) -> tuple[np.ndarray, ...]:
    """(r, theta, phi) of ``points`` about ``center``."""
    d = points - center
    r = np.linalg.norm(d, axis=1)
    theta = np.arccos(np.clip(d[:, 2] / np.maximum(r, 1e-300), -1.0, 1.0))
    phi = np.arctan2(d[:, 1], d[:, 0])
    return r, theta, phi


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


def growth_rate_theory(l: int | np.ndarray, gamma: float) -> np.ndarray:
    """Linear growth rate sigma_l = l(l+1)/4 (8 pi Gamma - l(l+1)/2) in units 1/t_c."""
    x = np.asarray(l, dtype=float) * (np.asarray(l, dtype=float) + 1.0)
    return x / 4.0 * (8.0 * np.pi * gamma - x / 2.0)


def fit_rate(t: np.ndarray, amplitude: np.ndarray) -> float:
    """Exponential rate of |amplitude|(t) by a linear least-squares fit of its logarithm."""
    return float(np.polyfit(np.asarray(t), np.log(np.abs(np.asarray(amplitude))), 1)[0])


def linear_window(t: np.ndarray, y: np.ndarray, *, tol: float = 0.002,
                  min_points: int = 5) -> tuple[int, int]:
    """The longest run of samples [i, j) over which y(t) is a straight line.

    "Straight" means the RMS deviation from the least-squares line is at most ``tol`` (for
    y = log S: a relative deviation of ~``tol``). Used to find the linear-growth window of a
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
