"""Sphere geometry converges at fitted rates for geometry orders 1 and 2."""

from __future__ import annotations

import math

import pytest
from mpi4py import MPI

from conftest import fit_slope
from membrane_fem.geometry import InversionCheck, create_surface_mesh, geometry_dofmap, min_quality
from membrane_fem.shape import shape_quantities
from meshes.sphere import sphere_arrays

LEVELS = [400, 800, 1600, 3200]
EXACT = {"area": 4 * math.pi, "volume": 4 * math.pi / 3, "E_b": 4 * math.pi}


def _errors(order):
    h, errs = [], {k: [] for k in EXACT}
    for nv in LEVELS:
        x, c = sphere_arrays(nv, order)
        mesh = create_surface_mesh(MPI.COMM_WORLD, x, c, order)
        q = shape_quantities(mesh)
        h.append(math.sqrt(4 * math.pi / mesh.topology.index_map(0).size_global))
        for k in EXACT:
            errs[k].append(abs(q[k] / EXACT[k] - 1))
    return h, errs


# (expected slope in h, tolerance, cap on the finest relative error)
RATES = {
    2: {"area": (4.0, 0.35, 1e-6), "volume": (4.0, 0.35, 1e-6), "E_b": (4.0, 0.35, 2e-6)},
    # P1 (Dziuk) bending energy converges slowly and irregularly on unstructured meshes.
    1: {"area": (2.0, 0.25, 2e-3), "volume": (2.0, 0.25, 3e-3), "E_b": (0.7, 0.6, 8e-3)},
}


@pytest.mark.parametrize("order", [1, 2])
def test_sphere_convergence(order):
    h, errs = _errors(order)
    for key, (rate, tol, cap) in RATES[order].items():
        slope = fit_slope(h, errs[key])
        assert abs(slope - rate) < tol, (
            f"order {order} {key}: slope {slope:.3f}, errors {errs[key]}")
        assert errs[key][-1] < cap, f"order {order} {key}: finest error {errs[key][-1]:.3e}"


def test_quality_and_inversion_check():
    x, c = sphere_arrays(412, 2)
    mesh = create_surface_mesh(MPI.COMM_WORLD, x, c, 2)
    assert 0.5 < min_quality(mesh) <= 1.0
    check = InversionCheck(mesh)
    assert check.count() == 0
    # push one edge node through the flat triangle: the element folds over
    g = mesh.geometry.x
    cell = geometry_dofmap(mesh)[0]
    # edge node of edge (1, 2) reflected through vertex 0: the curved cell folds over
    mid = 0.5 * (g[cell[1]] + g[cell[2]])
    g[cell[3]] = g[cell[0]] + 1.0 * (g[cell[0]] - mid)
    assert check.count() >= 1
