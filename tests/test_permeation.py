"""Finite permeability (forms/permeation.py): the hydraulic dissipation's Taylor test, its value
on a translation, the free translations and the linear theory of docs/formulation.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI
from test_forms import _bumpy_mesh

import forms.geometry as fg
import forms.permeation as fpm
from membrane_fem import scene as sc
from membrane_fem.linear import mode_rate
from membrane_fem.simulation import Simulation
from membrane_fem.spectral import growth_rate_theory, viscous_drag

COMM = MPI.COMM_WORLD


def _scalar(form):
    return COMM.allreduce(fem.assemble_scalar(fem.form(form)), op=MPI.SUM)


def test_hydraulic_dissipation_is_the_rayleighian_derivative():
    """(1/2) D_h(v + eps w) - (1/2) D_h(v) - eps a(v, w) = (eps^2 / 2) D_h(w): the remainder
    falls as eps^2 with the exact constant (the form is the Rayleighian's first variation)."""
    mesh = _bumpy_mesh()
    V = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
    dx, n = fg.measure(mesh, 6), fg.normal(mesh)
    v, w = fem.Function(V), fem.Function(V)
    v.interpolate(lambda x: np.vstack([np.sin(2 * x[1]), x[0] * x[2], np.cos(x[0]) - x[1]]))
    w.interpolate(lambda x: np.vstack([x[1] ** 2, np.sin(3 * x[2]), 0.5 * x[0]]))
    L = 0.3

    def half_D(eps):
        u = v + eps * w
        return 0.5 * _scalar(fpm.permeation(u, u, n, L, dx))

    slope = _scalar(fpm.permeation(v, w, n, L, dx))
    c = 0.5 * _scalar(fpm.permeation(w, w, n, L, dx))
    rem = np.array([half_D(e) - half_D(0.0) - e * slope for e in (1e-1, 5e-2, 2.5e-2)])
    assert np.all(np.log2(rem[:-1] / rem[1:]) > 1.99), rem
    assert rem / np.array([1e-2, 2.5e-3, 6.25e-4]) == pytest.approx(c, rel=1e-9)


def test_a_translation_dissipates_a_third_of_the_area_over_L_p():
    """D_h of v = e_z on the unit sphere: int n_z^2 dA / L_p = (4 pi / 3) / L_p."""
    from membrane_fem.geometry import create_surface_mesh
    from meshes.sphere import sphere_arrays

    mesh = create_surface_mesh(COMM, *sphere_arrays(800, 2), 2)
    dx, n = fg.measure(mesh, 4), fg.normal(mesh)
    e = ufl.as_vector([0.0, 0.0, 1.0])
    assert _scalar(fpm.permeation(e, e, n, 0.5, dx)) == pytest.approx(8 * math.pi / 3, rel=1e-5)


def test_translations_are_free_and_balanced_by_permeation():
    """Finite L_p: the translation multipliers vanish, the rotations stay fixed, and the
    computed flow has zero net permeation force int (v . n) n dA (the free force balance)."""
    scene = sc.load("growth", {"mesh.vertices": 412, "time.t_end": 0.0024,
                               "membrane.permeability": 0.2, "output.shapes": False})
    sim = Simulation(scene)
    sim.run(progress=False)
    s = sim.model.solver
    s.solve()  # on the final shape (the run's last solve was on the shape before)
    assert list(s.fixed_modes) == [False] * 3 + [True] * 3
    assert np.all(s.mu_rigid[:3] == 0.0)
    n = fg.normal(s.mesh)
    force = [_scalar(ufl.dot(s.v, n) * n[i] * s.dx) for i in range(3)]
    scale = _scalar(abs(ufl.dot(s.v, n)) * s.dx)
    assert max(abs(f) for f in force) < 1e-9 * scale, (force, scale)


def test_theory_drag():
    assert float(viscous_drag(2)) == pytest.approx(8 / 3)
    assert float(growth_rate_theory(2, 0.0, 1.0)) == pytest.approx(-4.5 * (8 / 3) / (11 / 3))
    assert float(growth_rate_theory(3, 1.0, math.inf)) == float(growth_rate_theory(3, 1.0))


# (l, L_p): Gamma = 0 relaxation at |sigma| dt = 0.005, 30 steps, the first 5 skipped, as the
# core tests; all but the first run with the slow tests (the default run under 10 minutes)
RELAX = [(2, 0.1), pytest.param(2, 1.0, marks=pytest.mark.slow),
         pytest.param(3, 0.1, marks=pytest.mark.slow), pytest.param(3, 1.0, marks=pytest.mark.slow)]


@pytest.mark.parametrize("l,permeability", RELAX)
def test_relaxation_rate_with_permeability(l, permeability):
    """Within 2% on 800 vertices, the error falling under refinement (412 -> 800) and
    with dt (dt -> dt/2 on 800 vertices)."""
    theory = float(growth_rate_theory(l, 0.0, permeability))
    dt = 0.005 / abs(theory)
    keys = {"membrane": {"permeability": permeability}}
    err = {nv: mode_rate(l, 0.0, dt, nv, 30, 5, **keys)[0] / theory - 1 for nv in (412, 800)}
    half = mode_rate(l, 0.0, dt / 2, 800, 60, 10, **keys)[0] / theory - 1
    assert abs(err[800]) < 0.02, err
    assert abs(err[800]) < abs(err[412]), err
    assert abs(half) < abs(err[800]), (half, err)


# Gamma = 1 growth: the core test's dt = 4e-4 scaled by the rate ratio, Richardson from dt
# and dt/2 on 412 vertices
GROW = [(3, 0.3), pytest.param(4, 0.3, marks=pytest.mark.slow),
        pytest.param(3, 3.0, marks=pytest.mark.slow), pytest.param(4, 3.0, marks=pytest.mark.slow)]


@pytest.mark.parametrize("l,permeability", GROW)
def test_growth_rate_with_permeability(l, permeability):
    theory = float(growth_rate_theory(l, 1.0, permeability))
    dt = 4e-4 * float(growth_rate_theory(l, 1.0)) / theory
    keys = {"membrane": {"permeability": permeability}}
    r1 = mode_rate(l, 1.0, dt, 412, 20, 3, amplitude=1e-3, **keys)[0]
    r2 = mode_rate(l, 1.0, dt / 2, 412, 40, 6, amplitude=1e-3, **keys)[0]
    e1, e2, ex = r1 / theory - 1, r2 / theory - 1, (2 * r2 - r1) / theory - 1
    assert abs(ex) < 0.02, (e1, e2, ex)
    assert abs(ex) < abs(e2) < abs(e1), (e1, e2, ex)
