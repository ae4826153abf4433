"""Lagged factorisation (solver.linear = lagged): the same trajectory as fresh LU every step, fewer
factorisations, refactorisation on demand."""

from __future__ import annotations

import numpy as np

from membrane_fem import scene as sc
from membrane_fem.simulation import Simulation


def _run(**solver):
    s = sc.load({"gamma": 1.0, "mesh": {"vertices": 412},
                 "initial": {"kind": "mode", "l": 4, "amplitude": 1e-3},
                 "time": {"dt": 4e-4, "t_end": 0.008}, "output": {"shapes": False},
                 "solver": solver})
    sim = Simulation(s)
    rows = sim.run(None, progress=False)
    return rows, dict(sim.solver.stats)


def test_lagged_matches_direct_with_fewer_factorisations():
    ref, st_ref = _run()
    lag, st_lag = _run(linear="lagged")
    assert [r["step"] for r in ref] == [r["step"] for r in lag]
    for key in ("E_b", "volume", "area", "D", "max_speed"):
        x = np.array([r[key] for r in ref])
        y = np.array([r[key] for r in lag])
        assert np.abs(x - y).max() <= 1e-8 * np.abs(x).max(), key
    assert st_ref["factorisations"] == st_ref["solves"]
    assert st_lag["factorisations"] < st_lag["solves"] / 2, st_lag
    assert st_lag["iterations"] > st_lag["solves"]  # it really iterates


def test_refactorises_when_iterations_grow():
    _, st = _run(linear="lagged", refactor_iterations=1)
    assert st["factorisations"] > 1, st

