"""Finite membrane permeability: hydraulic dissipation of the solvent flux through the membrane.

With no bulk flow the fluid on both sides is at rest, so the membrane's normal velocity v . n is
the solvent flux through it, driven against the hydraulic resistance 1/L_p (L_p in R^2 / mu,
``membrane.permeability``). Its dissipation rate enters D beside the surface viscosity's,

    D_h(v) = (1 / L_p) int (v . n)^2 dA,     bilinear form  (1 / L_p) int (v . n)(w . n) dA,

so the Rayleighian gains (1/2) D_h and the momentum equation the term (1/L_p)(v . n, w . n).
L_p = inf (the default) is the paper's limit and adds no form.
"""

from __future__ import annotations

import ufl


def permeation(v, w, n, permeability: float, dx) -> ufl.Form:
    """(1 / L_p) int (v . n)(w . n) dA; D_h(v) = permeation(v, v) is its dissipation rate."""
    return (1.0 / permeability) * ufl.dot(v, n) * ufl.dot(w, n) * dx
