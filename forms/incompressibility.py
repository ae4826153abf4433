"""Local area incompressibility tr E = div_G v = 0, enforced by the tension lambda."""

from __future__ import annotations

import ufl


def incompressibility(q, v, dx) -> ufl.Form:
    """int q div_G v dA. It enters the momentum equation as -int lambda div_G w."""
    return q * ufl.div(v) * dx
