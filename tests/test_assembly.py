"""Native block assembly (solver.assembly = "native", membrane_fem/assembly.py): the same solves
as dolfinx's blocked PETSc assembly, and re-assembly only of what the geometry or dt changed."""

from __future__ import annotations

import numpy as np
import pytest

from membrane_fem import scene as sc
from membrane_fem.simulation import Simulation
from membrane_fem.solver import MembraneSolver


def _solver(assembly: str, **scene):
    s = sc.load({"gamma": 1.0, "mesh": {"vertices": 412},
                 "initial": {"kind": "noise", "amplitude": 1e-2},
                 "time": {"dt": 1e-3, "t_end": 0.01}, "output": {"shapes": False},
                 "solver": {"assembly": assembly}, **scene})
    return Simulation(s).solver


def _fields(s) -> list[np.ndarray]:
    return [s.v.x.array.copy(), s.lam.x.array.copy(), s.kappa_new.x.array.copy()]


def _close(a: list[np.ndarray], b: list[np.ndarray], rtol: float) -> bool:
    return all(np.abs(x - y).max() <= rtol * np.abs(x).max() for x, y in zip(a, b, strict=True))


def _sequence(s) -> list[np.ndarray]:
    """Solves at X^n with dt and dt/2 (the extrapolated scheme's pair), then after a move."""
    out = []
    dt = float(s.dt_c.value)
    for _ in range(2):
        s.set_dt(dt)
        s.solve()
        out.append(_fields(s))
        s.set_dt(0.5 * dt)
        s.solve()
        out.append(_fields(s))
        s.move(0.5 * dt)
    return out


@pytest.mark.parametrize("implicit", [True, False])
def test_native_equals_petsc(implicit):
    ref = _sequence(_solver("petsc", bending={"implicit": implicit}))
    nat = _solver("native", bending={"implicit": implicit})
    assert nat.assembly == "native" and nat.A is None
    got = _sequence(nat)
    for a, b in zip(ref, got, strict=True):
        # the same values in the same matrix (summation order of the element kernels is the
        # same): equal to round-off of the factorisation at most, field by field
        assert _close(a, b, 1e-12)


def test_cached_solve_equals_a_fresh_solver():
    """The caches (blocks, curvature, rigid columns, bending force) against a new solver on the
    same moved geometry, which has no cache (both paths share the curvature caches, so the
    native-against-PETSc test alone would not see a stale one)."""
    s = _solver("native")
    dt = float(s.dt_c.value)
    s.solve()
    s.move(dt)
    s.set_dt(0.5 * dt)
    s.solve()  # the moved geometry, everything recomputed
    s.set_dt(dt)
    s.solve()  # the same geometry again: blocks, curvature and vectors from the cache
    cached = _fields(s)
    fresh = MembraneSolver(s.mesh, gamma=s.gamma, dt=dt)
    fresh.area_source.value = s.area_source.value
    fresh.solve()
    assert s.reused["curvature"] >= 1
    assert _close(_fields(fresh), cached, 1e-12)


def test_reassembles_only_what_changed():
    s = _solver("native")
    counts = s._blocks.counts
    nblocks = len(s._blocks.blocks)
    s.solve()
    assert counts == {"assembled": nblocks, "skipped": 0}
    s.solve()  # nothing changed
    assert counts == {"assembled": nblocks, "skipped": nblocks}
    assert s.reused["curvature"] == 1
    s.set_dt(0.5 * float(s.dt_c.value))
    s.solve()  # only the curvature mass block -kappa_b/(2 dt) (k, eta) has dt in it
    assert counts == {"assembled": nblocks + 1, "skipped": 2 * nblocks - 1}
    s.move(1e-3)
    s.solve()  # a new geometry: everything
    assert counts["assembled"] == 2 * nblocks + 1
    assert s.reused["curvature"] == 2


def test_kappa_change_recomputes_curvature():
    """A restored kappa (e.g. by a rejected trial step) must not hide a geometry change."""
    s = _solver("native")
    s.solve()
    k0 = s.kappa.x.array.copy()
    x0 = s.mesh.geometry.x.copy()
    s.move(1e-3)
    s.solve()
    s.mesh.geometry.x[:] = x0
    s.solve()  # back at X^0: recomputed (the cache holds the moved geometry)
    assert np.abs(s.kappa.x.array - k0).max() <= 1e-12 * np.abs(k0).max()
    s.kappa.x.array[:] *= 2.0  # overwritten without a geometry change
    s.update_curvature()
    assert np.abs(s.kappa.x.array - k0).max() <= 1e-12 * np.abs(k0).max()
