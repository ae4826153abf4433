"""Initial shapes: exact sphere, sphere plus a real spherical-harmonic mode, sphere plus noise.

A perturbation moves every node radially, X -> X (1 + delta(X)), with delta a function of the
node's direction only, so the perturbed mesh does not depend on how it is partitioned.
"""

from __future__ import annotations

import math

import numpy as np

from meshes.harmonics import real_sph_harm, real_ylm, spherical_angles


def resolution_lmax(vertices: int) -> int:
    """Highest degree a mesh of ``vertices`` vertices resolves: (l+1)^2 <= vertices / 4."""
    return max(2, int(math.floor(math.sqrt(vertices / 4.0))) - 1)


def mode_perturbation(x: np.ndarray, l: int, m: int, amplitude: float) -> np.ndarray:
    """Radius 1 + amplitude * Y_lm (real orthonormal Y_lm) at the directions of ``x``."""
    _, theta, phi = spherical_angles(x, np.zeros(3))
    return x * (1.0 + amplitude * real_ylm(l, m, theta, phi))[:, None]


def noise_coefficients(lmax: int, amplitude: float, seed: int) -> np.ndarray:
    """Seeded white-noise coefficients r_lm ~ amplitude * N(0, 1) for 2 <= l <= lmax."""
    rng = np.random.default_rng(seed)
    c = amplitude * rng.standard_normal((lmax + 1) ** 2)
    c[:4] = 0.0  # no volume (l = 0) or translation (l = 1) component
    return c


def noise_perturbation(x: np.ndarray, lmax: int, amplitude: float, seed: int) -> np.ndarray:
    """Radius 1 + sum_lm r_lm Y_lm with seeded white-noise coefficients up to ``lmax``."""
    _, theta, phi = spherical_angles(x, np.zeros(3))
    c = noise_coefficients(lmax, amplitude, seed)
    delta = np.zeros(len(x))
    chunk = 20000
    for i in range(0, len(x), chunk):
        delta[i:i + chunk] = real_sph_harm(lmax, theta[i:i + chunk], phi[i:i + chunk]) @ c
    return x * (1.0 + delta)[:, None]

