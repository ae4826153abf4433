"""Tangential redistribution (membrane_fem/redistribute.py): quality up, shape unchanged.

Quality measure: q = 4 sqrt(3) A / (a^2 + b^2 + c^2) of each cell's corner triangle (1 for an
equilateral triangle), the ``min_quality`` column of timeseries.csv.
"""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from conftest import mode_rate
from membrane_fem.geometry import InversionCheck, create_surface_mesh, min_quality, triangle_quality
from membrane_fem.redistribute import TangentialRedistribution
from membrane_fem.spectral import growth_rate_theory
from meshes.sphere import sphere_arrays


def _twisted_sphere(comm, vertices=800, twist=0.8):
    """The unit sphere with its nodes rotated about z by twist * z: a tangential shear."""
    x = cells = None
    if comm.rank == 0:
        x, cells = sphere_arrays(vertices, 2)
        th = twist * x[:, 2]
        c, s = np.cos(th), np.sin(th)
        x = np.stack([c * x[:, 0] - s * x[:, 1], s * x[:, 0] + c * x[:, 1], x[:, 2]], axis=1)
    return create_surface_mesh(comm, x, cells, 2)


def _max_radius_error(mesh) -> float:
    r = np.linalg.norm(mesh.geometry.x, axis=1)
    return mesh.comm.allreduce(float(np.abs(r - 1.0).max()), op=MPI.MAX)


def test_sheared_sphere_recovers_quality_on_the_sphere(comm):
    mesh = _twisted_sphere(comm)
    inv = InversionCheck(mesh)
    q0 = min_quality(mesh)
    red = TangentialRedistribution(mesh, strength=0.3)
    moves = [red.apply().max_move for _ in range(40)]
    q = min_quality(mesh)
    assert q > q0 + 0.08, (q0, q)
    assert inv.count() == 0
    # nodes move along the P2 surface, not off it: within its interpolation error of the sphere
    assert _max_radius_error(mesh) < 5e-5
    assert moves[-1] < 0.2 * moves[0], moves


def test_fraction_scales_the_whole_pass(comm):
    """``apply(fraction=f)``: every node, vertex and edge, moves by f times the full pass's
    correction (to first order; the error-controlled steps' share of a step, docs/formulation.md).
    Scaling the vertices only, with the edge nodes snapped back to their chord midpoints in
    full at every pass, would fail the edge-node check."""
    disp = {}
    for f in (1.0, 0.25):
        mesh = _twisted_sphere(comm)
        red = TangentialRedistribution(mesh, strength=0.3)
        x0 = mesh.geometry.x.copy()
        red.apply(fraction=f)
        disp[f] = np.linalg.norm(mesh.geometry.x - x0, axis=1)[: red.imap.size_local]
    vertex = red.is_vertex[: red.imap.size_local]
    ratio = disp[0.25] / np.maximum(disp[1.0], 1e-300)
    for part in (vertex, ~vertex):
        top = comm.allreduce(float(disp[1.0][part].max(initial=0.0)), op=MPI.MAX)
        assert top > 0.0
        big = part & (disp[1.0] > 0.5 * top)
        assert comm.allreduce(bool(np.all(np.abs(ratio[big] - 0.25) < 0.02)), op=MPI.LAND), (
            "vertex" if part is vertex else "edge")


def test_tangent_plane_would_leave_the_surface(comm):
    """The evaluation on the old P2 surface matters: the first pass's displacement, taken in
    the tangent plane, leaves the sphere ~10x further than the surface-following pass."""
    mesh = _twisted_sphere(comm)
    red = TangentialRedistribution(mesh, strength=0.3)
    x0 = mesh.geometry.x.copy()
    red.apply()
    d = mesh.geometry.x - x0
    n = x0 / np.linalg.norm(x0, axis=1, keepdims=True)
    tangent = x0 + d - np.sum(d * n, axis=1, keepdims=True) * n
    plane = comm.allreduce(float(np.abs(np.linalg.norm(tangent, axis=1) - 1).max()), op=MPI.MAX)
    assert _max_radius_error(mesh) < 0.2 * plane, (_max_radius_error(mesh), plane)


def test_regular_mesh_hardly_moves(comm):
    """A fresh gmsh sphere is near equilibrium: one pass moves nodes by 0.6% of the mean edge
    length on average (7.6% at most, around the irregular vertices)."""
    x = cells = None
    if comm.rank == 0:
        x, cells = sphere_arrays(800, 2)
    mesh = create_surface_mesh(comm, x, cells, 2)
    from membrane_fem.geometry import mean_edge_length

    h = mean_edge_length(mesh)
    res = TangentialRedistribution(mesh, strength=0.2).apply()
    assert res.mean_move < 0.01 * h and res.max_move < 0.1 * h, (res, h)


def test_quality_measure():
    eq = np.array([[[0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0]]], dtype=float)
    flat = np.array([[[0, 0, 0], [1, 0, 0], [2, 1e-9, 0]]], dtype=float)
    assert triangle_quality(eq)[0] == pytest.approx(1.0)
    assert triangle_quality(flat)[0] < 1e-8


def test_bad_strength(comm):
    mesh = _twisted_sphere(comm, vertices=412)
    for w in (0.0, 1.5):
        with pytest.raises(ValueError, match="redistribute_strength"):
            TangentialRedistribution(mesh, strength=w)


def test_growth_rate_unchanged():
    """Gamma = 1, l = 4 growth with and without redistribution: the same rate within 0.5%."""
    lag = mode_rate(4, 1.0, 4e-4, 412, 20, 3, amplitude=1e-3)
    ale = mode_rate(4, 1.0, 4e-4, 412, 20, 3, amplitude=1e-3, redistribute=True)
    assert abs(ale / lag - 1) < 5e-3, (lag, ale, float(growth_rate_theory(4, 1.0)))


def _gated(eta: float | None, steps: int = 8):
    """Gamma = 1, l = 4 growth on 412 vertices: rows and the simulation, with passes gated by
    ``mesh.redistribute_energy = eta`` (None: no redistribution)."""
    from membrane_fem import scene as sc
    from membrane_fem.simulation import Simulation

    mesh = {"vertices": 412, "redistribute": eta is not None,
            "redistribute_energy": eta or 0.0}
    s = sc.load({"gamma": 1.0, "initial": {"kind": "mode", "l": 4, "amplitude": 0.05},
                 "time": {"dt": 4e-4, "t_end": 4e-4 * steps}, "output": {"shapes": False},
                 "mesh": mesh})
    sim = Simulation(s)
    return sim.run(None, progress=False), sim


def test_energy_gate_undoes_the_passes_that_move_e_b():
    """mesh.redistribute_energy: a pass with |dE_b| > eta D dt is undone, the others kept.

    eta = 1e9 keeps every pass and reproduces the ungated run; a tiny eta undoes every pass and
    reproduces the Lagrangian run. On this near-sphere every pass changes E_b by less than 1% of
    the step's dissipated energy, so the gate of the folding runs (docs/robustness.md, "An
    energy gate") keeps them all. At an eta among the measured ratios each pass is kept exactly
    when it is within the bound.
    """
    always, _ = _gated(0.0)
    lagrange, _ = _gated(None)
    logged, sim_all = _gated(1e9)
    assert sim_all.counters.redistribution_undone == 0
    eb = lambda rows: np.array([r["E_b"] for r in rows])  # noqa: E731
    np.testing.assert_allclose(eb(logged), eb(always), rtol=0, atol=1e-12)
    assert np.abs(eb(always) - eb(lagrange)).max() > 1e-6  # the passes do change E_b

    def ratios(rows):  # row n + 1 carries the pass after step n, against D^n dt of step n
        return np.array([abs(b["redistribution_dE_b"]) / (a["D"] * a["dt"])
                         for a, b in zip(rows[:-1], rows[1:], strict=True)])

    assert np.all(ratios(logged) > 0) and ratios(logged).max() < 1e-2, ratios(logged)
    none, sim_none = _gated(1e-30)
    assert sim_none.counters.redistribution_undone == len(none) - 1
    np.testing.assert_allclose(eb(none), eb(lagrange), rtol=0, atol=1e-12)
    assert all(r["redistribution_move"] == 0 for r in none)
    eta = float(np.median(ratios(none)))
    some, _ = _gated(eta)
    kept = list(ratios(some) <= eta)
    moved = [b["redistribution_move"] > 0 for b in some[1:]]
    assert kept == moved, (kept, moved)
