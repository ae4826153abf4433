"""Real spherical harmonics (meshes/harmonics.py, imported through membrane_fem/spectral.py)
and the least-squares shape fit (membrane_fem/spectral.py)."""

from __future__ import annotations

import numpy as np

from membrane_fem.spectral import (
    fastest_rate,
    fit_coefficients,
    growth_rate_theory,
    mode_index,
    real_sph_harm,
    real_ylm,
    spherical_angles,
)


def test_recurrence_matches_scipy_to_degree_40():
    rng = np.random.default_rng(0)
    th, ph = rng.uniform(0, np.pi, 300), rng.uniform(-np.pi, np.pi, 300)
    fast = real_sph_harm(40, th, ph)
    ref = np.stack([real_ylm(l, m, th, ph) for l, m in mode_index(40)], axis=-1)
    assert np.abs(fast - ref).max() < 1e-12


def test_orthonormal_on_a_quadrature_grid():
    """Gauss-Legendre x uniform grid exact to degree 2*lmax: the Gram matrix is the identity."""
    lmax = 12
    xg, wg = np.polynomial.legendre.leggauss(lmax + 2)
    ph = np.linspace(0, 2 * np.pi, 2 * lmax + 3, endpoint=False)
    T, P = np.meshgrid(np.arccos(xg), ph, indexing="ij")
    W = np.outer(wg, np.full(len(ph), 2 * np.pi / len(ph))).ravel()
    Y = real_sph_harm(lmax, T.ravel(), P.ravel())
    G = (Y * W[:, None]).T @ Y
    assert np.abs(G - np.eye(len(G))).max() < 1e-12


def test_fit_recovers_exact_coefficients():
    rng = np.random.default_rng(1)
    v = rng.standard_normal((2000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    c = np.zeros((8 + 1) ** 2)
    c[0] = np.sqrt(4 * np.pi)
    c[4:] = 1e-3 * rng.standard_normal(len(c) - 4)
    _, th, ph = spherical_angles(v, np.zeros(3))
    pts = v * (real_sph_harm(8, th, ph) @ c)[:, None]
    assert np.abs(fit_coefficients(pts, np.zeros(3), 8) - c).max() < 1e-12


def test_growth_window_recovers_a_known_exponential():
    """Power of a mode: a decaying transient, then exp(2 sigma t), then saturation. The window
    is found automatically (default tolerance) and sigma comes back to 0.3% (measured -0.16%;
    a looser tolerance admits the onset of saturation: -0.5% at tol = 0.01)."""
    from membrane_fem.spectral import growth_rate_from_power

    sigma = 40.0
    t = np.linspace(0.0, 0.2, 401)
    amp = 1e-4 * np.exp(sigma * t) / np.sqrt(1.0 + (1e-4 * np.exp(sigma * t) / 0.05) ** 2)
    S = amp**2 + 1e-6 * np.exp(-400.0 * t)  # transient, growth, saturation at amplitude 0.05
    rate, i, j = growth_rate_from_power(t, S)
    assert abs(rate / sigma - 1) < 3e-3, (rate, t[i], t[j - 1])
    assert t[i] > 0.01 and t[j - 1] < 0.15, (t[i], t[j - 1])  # excludes both ends


def test_fastest_rate_is_the_largest_sigma_l():
    assert fastest_rate(1.0) == (float(growth_rate_theory(5, 1.0)), 5)
    rate, l = fastest_rate(1.0, 0.01)
    assert rate == max(float(growth_rate_theory(k, 1.0, 0.01)) for k in range(2, 80))
