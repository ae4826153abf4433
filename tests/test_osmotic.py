"""Trapped internal solute (forms/osmotic.py): the van 't Hoff law, its energy, the Taylor test
of its force, the defaults and the solver's pressure update."""

from __future__ import annotations

import math

import numpy as np
import pytest
import ufl
from dolfinx import fem
from test_forms import _assemble, _bumpy_mesh, _taylor

import forms.geometry as fg
import forms.osmotic as fos
import forms.pressure as fpr
from membrane_fem import scene as sc
from membrane_fem.shape import shape_quantities
from membrane_fem.simulation import Simulation

P0 = fpr.pressure_jump(1.0)


def test_law_vanishes_at_the_equilibrium_volume_and_is_the_energy_derivative():
    v0 = 4.0
    assert fos.osmotic_pressure(P0, 0.75, v0, v0) == pytest.approx(P0)
    assert fos.osmotic_pressure(P0, 0.75, v0, 0.75 * v0) == pytest.approx(0.0, abs=1e-12)
    assert fos.osmotic_pressure(P0, 0.75, v0, 0.7 * v0) < 0.0  # below V*: it inflates
    for vol in (3.9, 3.5, 3.1):
        h = 1e-5
        numeric = (fos.osmotic_energy(P0, 0.75, v0, vol + h)
                   - fos.osmotic_energy(P0, 0.75, v0, vol - h)) / (2 * h)
        assert numeric == pytest.approx(fos.osmotic_pressure(P0, 0.75, v0, vol), rel=1e-8)


def test_zero_reduced_volume_is_the_constant_jump_exactly():
    assert fos.osmotic_pressure(P0, 0.0, 4.0, 3.0) == P0
    assert fos.osmotic_energy(P0, 0.0, 4.0, 3.0) == P0 * 3.0


def test_osmotic_force_is_exact_variation():
    """dE_p[w] = [p](V) int w . n: Taylor remainders of E_p(V(X)) fall as eps^2."""
    mesh = _bumpy_mesh()
    V = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
    dx = fg.measure(mesh, 6)
    vol0 = shape_quantities(mesh)["volume"]
    v0 = vol0 / 0.95  # the shape has lost 5% of an initial volume; v* = 0.8

    def energy():
        return fos.osmotic_energy(P0, 0.8, v0, shape_quantities(mesh)["volume"])

    p = fos.osmotic_pressure(P0, 0.8, v0, vol0)
    dE = _assemble(fpr.pressure_force(mesh, p, ufl.TestFunction(V), dx))
    rem = _taylor(mesh, energy, dE, V)
    assert np.all(np.log2(rem[:-1] / rem[1:]) > 1.8), rem


def _growth(**keys):
    scene = sc.load("growth", {"mesh.vertices": 412, "time.t_end": 0.006,
                               "output.shapes": False, **keys})
    sim = Simulation(scene)
    return sim, sim.run(progress=False)


def test_explicit_defaults_equal_the_paper_model():
    """v* = 0 and L_p = inf written out give today's time series (the same numbers)."""
    _, base = _growth()
    _, explicit = _growth(**{"osmotic.reduced_volume": 0.0, "membrane.permeability": math.inf})
    assert base[0].keys() == explicit[0].keys()
    assert "pressure_jump" not in base[0] and "D_hydraulic" not in base[0]
    for a, b in zip(base, explicit, strict=True):
        for key in a:
            assert b[key] == pytest.approx(a[key], rel=1e-12, abs=1e-300), key


def test_pressure_follows_the_volume():
    sim, rows = _growth(**{"osmotic.reduced_volume": 0.8})
    v0, p0 = sim.model.volume0, fpr.pressure_jump(sim.scene["gamma"])
    assert v0 == pytest.approx(rows[0]["volume"], rel=1e-12)
    for r in rows:
        p = fos.osmotic_pressure(p0, 0.8, v0, r["volume"])
        assert r["pressure_jump"] == pytest.approx(p, rel=1e-12)
        assert r["E_p"] == pytest.approx(fos.osmotic_energy(p0, 0.8, v0, r["volume"]),
                                         rel=1e-12)



def test_resume_keeps_the_initial_volume(tmp_path):
    """A resumed run takes V_0 from the checkpoint, not from the shape it resumes at."""
    from test_checkpoint import _compare
    from test_cli import _cli, _rows

    args = ["growth", "--set", "mesh.vertices=412", "--set", "time.dt=0.001",
            "--set", "osmotic.reduced_volume=0.8", "--set", "output.every=5", "--no-progress"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert _cli("run", *args, "--set", "time.t_end=0.02", "--out", str(whole)).returncode == 0
    assert _cli("run", *args, "--set", "time.t_end=0.01", "--out", str(part)).returncode == 0
    r = _cli("run", "--resume", str(part), "--set", "time.t_end=0.02", "--no-progress")
    assert r.returncode == 0, r.stderr
    rows = _rows(part / "timeseries.csv")
    assert rows[-1]["volume"] != rows[0]["volume"]
    whole_rows = _rows(whole / "timeseries.csv")
    # a V_0 taken from the resumed shape would change [p] by 4e-5 (v* / (1 - v*) times the
    # relative volume change)
    for a, b in zip(whole_rows, rows, strict=True):
        assert b["pressure_jump"] == pytest.approx(a["pressure_jump"], rel=1e-12)
    # 1e-8: dE_p = [p] int v . n and area_power are cancellations; a resume changes them by
    # 3e-10 (2e-9 of their largest values) with and without solute alike
    _compare(whole_rows, rows, 1e-8)


def test_instant_budget_closes_with_solute_and_permeation(tmp_path):
    """The instantaneous budget (explicit bending, membrane_fem/budget.py) with [p](V) and the
    hydraulic dissipation in D closes to round-off, as the core one does."""
    from test_budget import _budget
    from test_cli import _cli

    out = tmp_path / "b"
    r = _cli("run", "growth", "--set", "mesh.vertices=412", "--set", "time.t_end=0.012",
             "--set", "osmotic.reduced_volume=0.7", "--set", "membrane.permeability=0.3",
             "--set", "output.instant_budget=true", "--set", "output.every=4",
             "--no-progress", "--out", str(out))
    assert r.returncode == 0, r.stderr
    budget = _budget(out)
    assert len(budget) == 4 and all(b["D"] > 0 for b in budget)
    assert max(b["residual_over_D"] for b in budget) < 1e-10


def test_pressure_increment_is_the_linearised_jump_at_the_new_volume():
    """The seventh border row: dp = dt [p]'(V^n) int v . n (Euler), so the step's jump is
    [p](V^n + dt int v . n) to first order; without solute there is no such row."""
    sim, _ = _growth(**{"osmotic.reduced_volume": 0.8, "time.scheme": "euler"})
    s = sim.model.solver
    assert s.nborder == 7 and s.implicit_pressure
    s.solve()
    vol = s.scalar(s.vol_form)
    rate = s.scalar(fem.form(ufl.dot(s.v, fg.normal(s.mesh)) * s.dx))
    dt = float(s.dt_c.value)
    slope = fos.osmotic_stiffness(s.p0, 0.8, s.volume0, vol)
    assert s.pressure_increment == pytest.approx(dt * slope * rate, rel=1e-8)
    h = 1e-6 * vol
    numeric = (fos.osmotic_pressure(s.p0, 0.8, s.volume0, vol + h)
               - fos.osmotic_pressure(s.p0, 0.8, s.volume0, vol - h)) / (2 * h)
    assert slope == pytest.approx(numeric, rel=1e-7)
    base, _ = _growth(**{"time.scheme": "euler"})
    assert base.model.solver.nborder == 6 and base.model.solver.pressure_increment == 0.0
    explicit, _ = _growth(**{"osmotic.reduced_volume": 0.8, "osmotic.implicit": False,
                             "time.scheme": "euler"})
    assert explicit.model.solver.nborder == 6 and not explicit.model.solver.implicit_pressure
