"""The DDG Stokes baseline (membrane_fem/ddg/): geometry, exact gradients, the Onsager solve,
and the Gamma = 0 relaxation of l = 2 against the linear theory (docs/ddg.md).

Pure numpy/scipy (no dolfinx); the whole file runs in well under a minute on one core.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from membrane_fem import ddg
from membrane_fem.spectral import growth_rate_theory


@functools.lru_cache(maxsize=None)
def _sphere(n: int) -> tuple[np.ndarray, np.ndarray]:
    from meshes.sphere import sphere_arrays

    x, cells = sphere_arrays(n, 1)
    x.setflags(write=False)
    cells.setflags(write=False)
    return x, cells


def _shape(n: int = 412) -> tuple[np.ndarray, np.ndarray]:
    """A visibly non-spherical shape: sphere + modes (3, 1) and (2, -2)."""
    from meshes.shapes import mode_perturbation

    x, cells = _sphere(n)
    return mode_perturbation(mode_perturbation(x, 3, 1, 0.15), 2, -2, 0.1), cells


def _taylor_remainders(f, grad, x, w, eps):
    f0 = f(x)
    slope = float(np.sum(grad * w))
    return np.array([abs(f(x + e * w) - f0 - e * slope) for e in eps])


def test_sphere_is_outward_and_convex():
    x, cells = _sphere(412)
    mem = ddg.DDGMembrane(x, cells)
    assert np.array_equal(mem.cells, cells)  # not flipped: sphere_arrays is outward
    assert abs(mem.volume() / (4 * math.pi / 3) - 1) < 0.02
    Ht, Ai = mem.mean_curvature()
    assert np.all(Ht > 0)  # dihedral angles positive on a convex surface
    assert abs(np.sum(Ht) / (4 * math.pi) - 1) < 0.02  # int H dA = 4 pi R
    # an inward copy is flipped on construction
    flipped = ddg.DDGMembrane(x, cells[:, [0, 2, 1]])
    assert flipped.volume() > 0
    assert abs(flipped.bending_energy() - mem.bending_energy()) < 1e-12


def test_sphere_bending_energy_converges_to_4pi():
    """E_b -> 4 pi kappa_b (H = 1): error falls monotonically, at least like h^1 (measured
    slope ~1.3 over 412..1600 vertices, docs/ddg.md)."""
    h, err = [], []
    for n in (412, 800, 1600):
        mem = ddg.DDGMembrane(*_sphere(n))
        h.append(mem.mean_edge_length())
        err.append(mem.bending_energy() / (4 * math.pi) - 1)
    assert all(e > 0 for e in err), err
    assert err[0] > err[1] > err[2], err
    slope = np.polyfit(np.log(h), np.log(err), 1)[0]
    assert slope > 1.0, (slope, err)
    assert err[2] < 3e-3, err


@pytest.mark.parametrize("which", ["bending", "volume", "area"])
def test_taylor_gradients(which):
    """Exact gradients: the first-order Taylor remainder falls as eps^2 (slope 2)."""
    x, cells = _shape()
    mem = ddg.DDGMembrane(x, cells, gamma=0.3)
    if which == "bending":
        grad, f = mem.bending_gradient(), lambda y: ddg.DDGMembrane(y, cells).bending_energy()
    elif which == "volume":
        grad, f = mem.volume_gradient(), lambda y: ddg.DDGMembrane(y, cells).volume()
    else:  # the area gradient is the row sum of B: sum_f A_f g_a
        grad = np.asarray(mem.divergence_matrix().sum(axis=0)).reshape(-1, 3)
        f = lambda y: ddg.DDGMembrane(y, cells).area()  # noqa: E731
    w = np.random.default_rng(3).standard_normal(x.shape) * mem.mean_edge_length()
    eps = np.array([1e-2, 5e-3, 2.5e-3, 1.25e-3])
    rem = _taylor_remainders(f, grad, x, w, eps)
    rates = np.log2(rem[:-1] / rem[1:])
    assert np.all(np.abs(rates - 2.0) < 0.15), (rates, rem)


def test_rigid_invariance():
    """Energies invariant, gradients covariant under a rigid motion; rigid velocities lie in the
    kernels of K and B; the load has no net force or torque."""
    x, cells = _shape()
    mem = ddg.DDGMembrane(x, cells, gamma=0.5)
    th = 0.7
    R = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]])
    R = R @ np.array([[1, 0, 0], [0, math.cos(0.3), -math.sin(0.3)], [0, math.sin(0.3),
                                                                       math.cos(0.3)]])
    moved = ddg.DDGMembrane(x @ R.T + np.array([0.3, -1.2, 2.0]), cells, gamma=0.5)
    for name in ("bending_energy", "volume", "area"):
        a, b = getattr(mem, name)(), getattr(moved, name)()
        assert abs(a - b) < 1e-12 * abs(a), name
    g, gm = mem.bending_gradient(), moved.bending_gradient()
    assert np.abs(g @ R.T - gm).max() < 1e-10 * np.abs(g).max()
    Z = mem.rigid_modes()
    K, B = mem.dissipation_matrix(), mem.divergence_matrix()
    assert np.abs(K @ Z).max() < 1e-12 * abs(K).max()
    assert np.abs(B @ Z).max() < 1e-12 * abs(B).max()
    load = mem.energy_gradient().reshape(-1)
    assert np.abs(Z.T @ load).max() < 1e-11 * np.linalg.norm(load)


@pytest.mark.parametrize("tension", ["face", "vertex"])
def test_power_identity_and_incompressibility(tension):
    """D + dE_b + dE_p = 0 to round-off for the solved v, D > 0, the constraint holds (per face
    for tension="face", per vertex dual area for "vertex"), and v has no rigid component."""
    x, cells = _shape()
    mem = ddg.DDGMembrane(x, cells, gamma=0.3, tension=tension)
    f = mem.velocity()
    assert f.D > 0 and f.dE_b < 0
    assert abs(f.residual) < 1e-9 * f.D, (f.D, f.dE_b, f.dE_p)
    assert abs(f.D - float(f.v.reshape(-1) @ (mem.dissipation_matrix() @ f.v.reshape(-1)))) \
        < 1e-10 * f.D
    vmax = np.linalg.norm(f.v, axis=1).max()
    scale = vmax / mem.mean_edge_length()
    C = mem.constraint_matrix()
    A, _, _ = mem.face_geometry()
    assert np.abs(C @ f.v.reshape(-1)).max() < 1e-10 * scale * A.mean()
    if tension == "face":
        assert f.max_div < 1e-10 * scale
    assert np.abs(mem.rigid_modes().T @ f.v.reshape(-1)).max() < 1e-12 * vmax * math.sqrt(
        mem.nverts)
    # the total area rate is sum_f A_f div_f = 0 while the volume changes under pressure
    dA = float(np.asarray(mem.divergence_matrix().sum(axis=0)).reshape(-1) @ f.v.reshape(-1))
    dV = float(mem.volume_gradient().reshape(-1) @ f.v.reshape(-1))
    assert abs(dA) < 1e-10 * scale * mem.area()
    assert abs(dV) > 1e-6 * vmax


def test_sphere_with_pressure_is_in_equilibrium_up_to_mesh_noise():
    """On the sphere the pressure load [p] dV is balanced by a uniform multiplier, lambda dA:
    lambda = +[p]R/2 (the sign of the FEM's assembled -int lambda div w; the physical surface
    tension is -lambda = -[p]R/2, a compression). The discrete area-mean multiplier reproduces
    it within the mesh error (bending adds kappa_b O(h^2))."""
    x, cells = _sphere(412)
    gamma = 0.5
    mem = ddg.DDGMembrane(x, cells, gamma=gamma)
    f = mem.velocity()
    A, _, _ = mem.face_geometry()
    lam = float(np.sum(A * f.tension) / np.sum(A))
    expected = ddg.pressure_jump(gamma) / 2
    assert abs(lam / expected - 1) < 0.02, (lam, expected)


def test_stability_limit_matches_h4_law():
    """The forward-Euler limit dt_max = 2/rho(dv/dX) on the 412-vertex sphere is ~0.17 h^4."""
    mem = ddg.DDGMembrane(*_sphere(412))
    dt_max, _ = ddg.stability_limit(mem)
    c = dt_max / mem.mean_edge_length() ** 4
    assert 0.12 < c < 0.25, (dt_max, c)


def test_run_scene_columns_and_csv(tmp_path):
    rows = ddg.run_scene({"gamma": 0.2, "mesh": {"vertices": 412},
                          "initial": {"kind": "noise", "amplitude": 1e-3, "seed": 2},
                          "time": {"dt": 5e-5, "t_end": 5e-4}}, out=tmp_path)
    assert len(rows) == 11 and rows[-1]["t"] == pytest.approx(5e-4)
    for col in ddg.COLUMNS:
        assert col in rows[0], col
    for r in rows:
        assert abs(r["residual"]) < 1e-9 * r["D"]
    # the energy falls (D > 0) and the area is conserved to O(dt^2) per step
    assert rows[-1]["E_b"] + rows[-1]["E_p"] < rows[0]["E_b"] + rows[0]["E_p"]
    assert abs(rows[-1]["area_drift"]) < 1e-5
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[:len(ddg.COLUMNS)] == ddg.COLUMNS


def test_relaxation_rate_l2_gamma0():
    """Gamma = 0, l = 2 decays at sigma = -4.5 (theory): measured -4.533 (+0.7%) on 412 vertices
    (dt = 1e-4, t in [0.001, 0.004], +-1e-3 pair, docs/ddg.md); held to 2%. (A single run
    with eps = 1e-3, without the pair, gives -7.8 on this window: the sphere's own relaxation.)"""
    theory = float(growth_rate_theory(2, 0.0))
    rate, info = ddg.linear_mode_rate(2, 412, 1e-4, 0.004, skip=0.001)
    assert abs(rate / theory - 1) < 0.02, (rate, theory)
    assert info["max_residual_over_D"] < 1e-9
    assert abs(info["final_area_drift"]) < 1e-4


def test_l4_face_tension_locks_vertex_tension_does_not():
    """Known limitation, measured (docs/ddg.md): with one tension per face (P1/P0, 2n
    constraints on 3n velocities) l = 4 decays ~37% too slowly on 412 and 800 vertices (22% on
    1600); the dual-area vertex tension (tension="vertex") gives -48.6 (-2.8%) on 412 vertices.
    If the first assertion starts failing, the locking has been cured: update docs/ddg.md."""
    theory = float(growth_rate_theory(4, 0.0))
    face, _ = ddg.linear_mode_rate(4, 412, 1e-4, 0.0015, skip=0.0003)
    vertex, _ = ddg.linear_mode_rate(4, 412, 5e-5, 0.0015, skip=0.0003, tension="vertex")
    assert -0.45 < face / theory - 1 < -0.25, face
    assert abs(vertex / theory - 1) < 0.05, vertex
