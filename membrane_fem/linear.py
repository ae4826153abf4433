"""The single-mode linear run: one spherical-harmonic mode Y_l0 grown (Gamma > 0) or relaxed
(Gamma = 0) in-process from the sphere, and its exponential rate.

The rate is the least-squares slope of log |mode_amplitude| over the rows from ``skip`` on
(:func:`membrane_fem.spectral.fit_rate`), to compare with the linear theory's
sigma_l = l(l+1)/4 (8 pi Gamma - l(l+1)/2) (:func:`membrane_fem.spectral.growth_rate_theory`).
Used by the rate tests (tests/conftest.py), scripts/linear_rates.py, scripts/work_precision.py,
scripts/mode_error_split.py and scripts/bench_core.py.
"""

from __future__ import annotations

import numpy as np

from membrane_fem import _backend  # noqa: F401

# isort: split

from membrane_fem import scene as sc
from membrane_fem.simulation import Simulation
from membrane_fem.spectral import fit_rate


def mode_scene(l: int, gamma: float, dt: float, vertices: int, nsteps: int,
               amplitude: float = 1e-4, *, mesh: dict | None = None,
               bending: dict | None = None, solver: dict | None = None,
               membrane: dict | None = None, **time_keys) -> dict:
    """The resolved scene of a mode run: ``nsteps`` steps of ``dt`` on the ``vertices`` sphere
    with Y_l0 of ``amplitude``, no shape series. ``mesh``, ``bending``, ``solver`` and
    ``membrane``: more keys
    of those tables (only the tables given are set); ``time_keys``: more keys of ``[time]``."""
    raw: dict = {"gamma": gamma, "mesh": {"vertices": vertices, **(mesh or {})},
                 "initial": {"kind": "mode", "l": l, "amplitude": amplitude},
                 "time": {"dt": dt, "t_end": dt * nsteps, **time_keys},
                 "output": {"shapes": False}}
    if bending is not None:
        raw["bending"] = bending
    if solver is not None:
        raw["solver"] = solver
    if membrane is not None:
        raw["membrane"] = membrane
    return sc.load(raw)


def mode_rows(l: int, gamma: float, dt: float, vertices: int, nsteps: int,
              amplitude: float = 1e-4, **keys) -> list[dict]:
    """The rows (one per step, step 0 first) of the mode run of :func:`mode_scene`."""
    return Simulation(mode_scene(l, gamma, dt, vertices, nsteps, amplitude, **keys)).run(
        None, progress=False)


def mode_rate(l: int, gamma: float, dt: float, vertices: int, nsteps: int, skip: int,
              amplitude: float = 1e-4, **keys) -> tuple[float, float]:
    """(rate, max |residual| / D) of the mode run of :func:`mode_scene` over the rows from
    ``skip`` on: the fitted exponential rate of ``mode_amplitude`` and the largest power-budget
    residual relative to the dissipation. ``keys``: as for :func:`mode_scene`."""
    rows = mode_rows(l, gamma, dt, vertices, nsteps, amplitude, **keys)
    t = np.array([r["t"] for r in rows])[skip:]
    a = np.array([r["mode_amplitude"] for r in rows])[skip:]
    res = max(abs(r["residual"]) / r["D"] for r in rows[skip:])
    return fit_rate(t, a), res
