"""Energy-force consistency (Taylor tests) for every force, and invariances of the forms."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

import forms.bending as fb
import forms.dissipation as fd
import forms.geometry as fg
import forms.pressure as fpr
from membrane_fem.geometry import create_surface_mesh, node_of_dof
from membrane_fem.shape import shape_quantities
from meshes.sphere import sphere_arrays


def _bumpy_mesh(order=2):
    x, c = sphere_arrays(412, order)
    x = x * np.array([1.0, 1.1, 0.9]) + 0.05 * np.sin(3 * x[:, [1, 2, 0]])
    return create_surface_mesh(MPI.COMM_WORLD, x, c, order)


def _assemble(form):
    import dolfinx.la

    vec = fem.assemble_vector(fem.form(form))
    vec.scatter_reverse(dolfinx.la.InsertMode.add)
    return vec.array


def _taylor(mesh, energy, dE_vec, V):
    """Return Taylor remainders |E(X + eps d) - E(X) - eps dE.d| for decreasing eps."""
    rng = np.random.default_rng(3)
    d = rng.standard_normal(mesh.geometry.x.shape) * 1e-2
    dof_node = node_of_dof(V)
    dv = d[dof_node].ravel()
    own = V.dofmap.index_map.size_local * 3
    slope = MPI.COMM_WORLD.allreduce(float(dE_vec[:own] @ dv[:own]))
    x0 = mesh.geometry.x.copy()
    e0 = energy()
    rem = []
    for eps in (1e-2, 5e-3, 2.5e-3, 1.25e-3):
        mesh.geometry.x[:] = x0 + eps * d
        rem.append(abs(energy() - e0 - eps * slope))
    mesh.geometry.x[:] = x0
    return np.array(rem)


@pytest.mark.parametrize("curvature_degree", [1, 2])
def test_bending_force_is_exact_variation(curvature_degree):
    mesh = _bumpy_mesh()
    V = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
    dx = fg.measure(mesh, 6)
    K = fem.functionspace(mesh, ("Lagrange", curvature_degree, (3,)))
    kappa = fem.Function(K)
    # kappa at X: L2 projection of Delta_G X (same solve as the solver)
    from membrane_fem.solver import MembraneSolver

    solver = MembraneSolver(mesh, gamma=0.0, dt=1e-3, curvature_degree=curvature_degree)
    solver.update_curvature()
    kappa.x.array[:] = solver.kappa.x.array
    w = ufl.TestFunction(V)
    dE = _assemble(fb.bending_force(mesh, kappa, 1.0, w, dx))

    def energy():
        return shape_quantities(mesh, curvature_degree=curvature_degree)["E_b"]

    rem = _taylor(mesh, energy, dE, V)
    rates = np.log2(rem[:-1] / rem[1:])
    assert np.all(rates > 1.8), f"Taylor remainders {rem}, rates {rates}"


def test_pressure_force_is_exact_variation():
    mesh = _bumpy_mesh()
    V = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
    dx = fg.measure(mesh, 6)
    w = ufl.TestFunction(V)
    dV = _assemble(fpr.pressure_force(mesh, 1.0, w, dx))
    # the same vector from UFL's shape derivative of the volume form
    dV_ufl = _assemble(ufl.derivative(fg.volume(mesh, dx), ufl.SpatialCoordinate(mesh), w))
    assert np.allclose(dV, dV_ufl, atol=1e-12)

    def energy():
        return shape_quantities(mesh)["volume"]

    rem = _taylor(mesh, energy, dV, V)
    assert np.all(np.log2(rem[:-1] / rem[1:]) > 1.8), rem


def test_rigid_motions_are_free():
    """A rigid velocity has zero dissipation and zero surface divergence."""
    mesh = _bumpy_mesh()
    V = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
    dx = fg.measure(mesh, 6)
    n = fg.normal(mesh)
    v = fem.Function(V)
    v.interpolate(lambda x: np.vstack([0.3 - 0.2 * x[1] + 0.5 * x[2], 0.2 * x[0] - 0.1,
                                       -0.5 * x[0] + 0.7]))
    D = MPI.COMM_WORLD.allreduce(fem.assemble_scalar(fem.form(fd.dissipation(v, v, n, 1.0, dx))))
    div = MPI.COMM_WORLD.allreduce(fem.assemble_scalar(fem.form(ufl.div(v) ** 2 * dx)))
    assert D < 1e-20 and div < 1e-20


def test_pressure_jump_matches_gamma():
    assert fpr.pressure_jump(1.0) == pytest.approx(16 * np.pi)
