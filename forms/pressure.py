"""Pressure work E_p = [p] V, [p] = p_out - p_in = 16 pi Gamma kappa_b / R^3 (> 0 deflates)."""

from __future__ import annotations

import ufl

from forms.geometry import normal, volume


def pressure_jump(gamma: float) -> float:
    """[p] in units kappa_b / R^3 for the paper's Gamma = [p] R^3 / (16 pi kappa_b)."""
    import math

    return 16.0 * math.pi * gamma


def pressure_energy(mesh, p, dx) -> ufl.Form:
    """E_p = [p] V."""
    return p * volume(mesh, dx)


def pressure_force(mesh, p, w, dx) -> ufl.Form:
    """dE_p[w] = [p] int w . n dA, the exact first variation of the discrete enclosed volume."""
    return p * ufl.dot(w, normal(mesh)) * dx
