"""Viscous dissipation D = 2 mu int E:E dA (surface Newtonian fluid, Scriven/Arroyo-DeSimone)."""

from __future__ import annotations

import ufl

from forms.geometry import strain_rate


def dissipation(v, w, n, mu: float, dx) -> ufl.Form:
    """Bilinear form 2 mu int E(v):E(w) dA; D(v) = dissipation(v, v) is the dissipation rate."""
    return 2.0 * mu * ufl.inner(strain_rate(v, n), strain_rate(w, n)) * dx
