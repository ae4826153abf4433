"""Local area incompressibility tr E = div_G v = 0, enforced by the tension lambda."""

from __future__ import annotations

import ufl


def incompressibility(q, v, dx) -> ufl.Form:
    """int q div_G v dA. It enters the momentum equation as -int lambda div_G w."""
    return q * ufl.div(v) * dx


def area_source(q, s, dx) -> ufl.Form:
    """int q s dA: right-hand side of div_G v = s, a uniform area-drift feedback.

    ``s = beta (A_0 - A) / (A dt)`` returns the total area to A_0 over one step; the explicit
    update X + dt v changes the area at O(dt^2 |grad v|^2) per step, which this removes.
    s = 0 is the exact constraint.
    """
    return s * q * dx
