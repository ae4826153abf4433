"""Trapped internal solute (van 't Hoff): the pressure jump falls as the volume falls.

A fixed amount of impermeable solute inside makes the inner osmotic pressure inversely
proportional to the volume, so that with [p]_0 the jump at the initial volume V_0 and V* = v* V_0
the volume at which the jump vanishes (v* the reduced volume ``osmotic.reduced_volume``),

    [p](V) = [p]_0 (1 - V*/V) / (1 - v*),                                   (> 0 for V > V*)
    E_p(V) = [p]_0 / (1 - v*) (V - V* ln(V / V_0)),     dE_p/dV = [p](V),  d2E_p/dV2 > 0.

Its first variation is dE_p[w] = [p](V) int w . n dA, the constant-jump form of
forms/pressure.py at the current jump, so the solver evaluates that form with [p] = [p](V^n);
the time step takes the jump at the new volume, linearised with d[p]/dV (membrane_fem/solver.py).
v* = 0 is the paper's constant jump, E_p = [p]_0 V (the same numbers: no logarithm is taken).
Units: [p] in kappa_b / R^3, V in R^3, E_p in kappa_b.
"""

from __future__ import annotations

import math


def osmotic_pressure(p0: float, reduced_volume: float, volume0: float, volume: float) -> float:
    """[p](V) = [p]_0 (1 - V*/V) / (1 - v*), V* = v* V_0 (``p0`` itself when v* = 0)."""
    if reduced_volume == 0.0:
        return p0
    return p0 * (1.0 - reduced_volume * volume0 / volume) / (1.0 - reduced_volume)


def osmotic_stiffness(p0: float, reduced_volume: float, volume0: float, volume: float) -> float:
    """d[p]/dV = [p]_0 V* / (V^2 (1 - v*)) (> 0: the jump falls as the volume falls)."""
    return p0 * reduced_volume * volume0 / (volume**2 * (1.0 - reduced_volume))


def osmotic_energy(p0: float, reduced_volume: float, volume0: float, volume: float) -> float:
    """E_p(V) = [p]_0 / (1 - v*) (V - V* ln(V / V_0)) (``p0 V`` when v* = 0)."""
    if reduced_volume == 0.0:
        return p0 * volume
    v_star = reduced_volume * volume0
    return p0 * (volume - v_star * math.log(volume / volume0)) / (1.0 - reduced_volume)
