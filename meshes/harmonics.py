"""Real spherical harmonics on the unit sphere (numpy/scipy).

Real orthonormal harmonics (int Y_lm Y_l'm' dOmega = delta):
    Y_l0 = Y_l^0,  Y_lm = sqrt(2) (-1)^m Re Y_l^m (m > 0), Y_lm = sqrt(2) (-1)^m Im Y_l^|m| (m < 0),
with the complex Y_l^m of ``scipy.special.sph_harm_y`` (theta polar, phi azimuth). They give the
initial perturbations (:mod:`meshes.shapes`) and the shape spectra
(:mod:`membrane_fem.spectral`).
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
