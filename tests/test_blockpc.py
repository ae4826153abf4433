"""The iterative solver (solver.linear = iterative, membrane_fem.blockpc): the fresh-LU
trajectory to its Krylov tolerance, a preconditioner reused across steps, every piece reachable
through the mf_stokes_ options prefix, and the replaced key's message."""

from __future__ import annotations

import numpy as np
import pytest

from membrane_fem import scene as sc
from membrane_fem.simulation import Simulation


def _run(nsteps: int = 20, tables: dict | None = None, **solver):
    s = sc.load({"gamma": 1.0, "mesh": {"vertices": 412},
                 "initial": {"kind": "mode", "l": 4, "amplitude": 1e-3},
                 "time": {"dt": 1.2e-3, "t_end": 1.2e-3 * nsteps, "scheme": "euler"},
                 "output": {"shapes": False}, "solver": solver, **(tables or {})})
    sim = Simulation(s)
    rows = sim.run(None, progress=False)
    return rows, dict(sim.solver.stats)


@pytest.fixture(scope="module")
def lu_rows():
    return _run(linear="lu")[0]


def _agree(a, b, rtol):
    """The trajectory to ``rtol``; the budget residual, a difference of the power terms that
    carries the Krylov error, to 10 rtol of their size."""
    assert [r["step"] for r in a] == [r["step"] for r in b]
    for key in ("E_b", "volume", "area", "D", "max_speed", "residual"):
        x = np.array([r[key] for r in a])
        y = np.array([r[key] for r in b])
        if key == "residual":
            scale = 10 * np.abs([r[k] for r in a for k in ("D", "dE_b")]).max()
        else:
            scale = np.abs(x).max()
        assert np.abs(x - y).max() <= rtol * scale, (key, np.abs(x - y).max() / scale)


def test_iterative_follows_lu_over_20_growth_steps(lu_rows):
    rows, st = _run(linear="iterative")
    _agree(lu_rows, rows, 1e-8)
    assert st["factorisations"] < st["solves"] / 2, st  # the preconditioner is reused
    assert st["iterations"] > 5 * st["solves"], st  # it really iterates


def test_iterative_with_solute_and_permeation_follows_lu():
    """The solute law's pressure row (its own entry in the (lambda, mu) block) and the free
    translations of finite permeability: the LU trajectory to 1e-8 over 8 steps."""
    tables = {"osmotic": {"reduced_volume": 0.8}, "membrane": {"permeability": 0.5}}
    lu, _ = _run(nsteps=8, tables=tables, linear="lu")
    rows, st = _run(nsteps=8, tables=tables, linear="iterative")
    _agree(lu, rows, 1e-8)
    assert st["iterations"] > 5 * st["solves"], st


def test_the_velocity_block_solver_is_an_option(lu_rows):
    """A user replaces GAMG by LU on the velocity block from the options database: the same
    trajectory, fewer outer iterations."""
    from petsc4py import PETSc

    opts = PETSc.Options()
    key = "mf_stokes_fieldsplit_s_fieldsplit_v_pc_type"
    opts[key] = "lu"
    try:
        rows, st = _run(nsteps=5, linear="iterative")
    finally:
        opts.delValue(key)
    _agree(lu_rows[:6], rows, 1e-8)
    _, st_gamg = _run(nsteps=5, linear="iterative")
    assert st["iterations"] < st_gamg["iterations"], (st, st_gamg)


def test_old_lagged_key_says_what_to_write():
    with pytest.raises(sc.SceneError, match='solver.linear = "lagged"'):
        sc.load({"gamma": 1.0, "time": {"t_end": 0.01}, "solver": {"lagged_lu": True}})
    with pytest.raises(sc.SceneError, match='solver.linear = "lu"'):
        sc.load({"gamma": 1.0, "time": {"t_end": 0.01}, "solver": {"lagged_lu": False}})
    with pytest.raises(sc.SceneError, match="solver.linear"):
        sc.load({"gamma": 1.0, "time": {"t_end": 0.01}, "solver": {"linear": "cg"}})
