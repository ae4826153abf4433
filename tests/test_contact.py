"""Tangent-point contact (membrane_fem/contact.py): energy, force consistency, resting gap."""

import numpy as np
import pytest
import scipy.sparse
from mpi4py import MPI

from membrane_fem import contact as mcontact
from membrane_fem.contact import ContactParams, TangentPointContact, flat_sheet_pressure, xi_for_gap
from membrane_fem.geometry import create_surface_mesh
from meshes.sphere import sphere_arrays
from sheets import sheet, two_sheets


def _mesh(x, cells, order=2):
    return create_surface_mesh(MPI.COMM_SELF, x, cells, order)


def _plate_over_floor(n: int, gap: float, order: int = 2):
    """A unit plate (normal +z) ``gap`` above a larger floor (normal -z), lattices offset."""
    x1, c1 = sheet(int(n * 1.6), 1.6, order, 0.0, flip=True)
    x2, c2 = sheet(n, 1.0, order, 0.0)
    s = 1.0 / n
    x2 = x2 + np.array([0.3 * s, 0.37 * s, gap])
    mesh = _mesh(np.vstack([x1, x2]), np.vstack([c1, c2 + len(x1)]), order)
    plate = np.asarray(mesh.geometry.input_global_indices) >= len(x1)
    return mesh, plate


def brute_force_energy(y, nu, w, xi, alpha, cutoff):
    """All-pairs reference of the vertex-quadrature energy."""
    d = y[:, None, :] - y[None, :, :]
    r2 = np.einsum("ijk,ijk->ij", d, d)
    s = np.einsum("ik,ijk->ij", nu, d)
    np.fill_diagonal(r2, 1.0)
    K = np.abs(s) ** alpha / r2**alpha
    K[(r2 >= cutoff**2) | np.eye(len(y), dtype=bool)] = 0.0
    return xi * np.einsum("i,j,ij->", w, w, K)


def test_energy_matches_all_pairs_reference():
    """KD-tree pairs, cutoff and point merging reproduce an all-pairs sum on a bumpy sphere."""
    x, c = sphere_arrays(412, 1)
    rng = np.random.default_rng(3)
    x = x * (1 + 0.05 * rng.standard_normal((len(x), 1)))
    mesh = _mesh(x, c, 1)
    ct = TangentPointContact(mesh, ContactParams(xi=1.0, cutoff=0.4, depth=0))
    res = ct.evaluate()
    X = mesh.geometry.x
    cells = ct.dofmap
    fn = np.cross(X[cells[:, 1]] - X[cells[:, 0]], X[cells[:, 2]] - X[cells[:, 0]]) / 2
    area = np.linalg.norm(fn, axis=1)
    w = np.zeros(len(X))
    nrm = np.zeros_like(X)
    for k in range(3):
        np.add.at(w, cells[:, k], area / 3)
        np.add.at(nrm, cells[:, k], fn / 3)
    nu = nrm / np.linalg.norm(nrm, axis=1)[:, None]
    ref = brute_force_energy(X, nu, w, 1.0, 4.0, 0.4)
    assert res.energy == pytest.approx(ref, rel=1e-12)
    assert res.npoints == len(X)


@pytest.mark.parametrize("order", [1, 2])
def test_parallel_sheets_continuum_limit(order):
    """Resolved lattice (spacing = gap / 2): energy and force of two planes within 1% and 2%."""
    gap, xi, alpha = 0.04, 1e-5, 4.0
    mesh, plate = _plate_over_floor(48, gap, order)
    res = TangentPointContact(mesh, ContactParams(xi=xi, cutoff=0.2, depth=0)).evaluate()
    force = -res.node_grad[plate, 2].sum()
    assert force == pytest.approx(flat_sheet_pressure(xi, alpha, gap), rel=0.02)
    energy = 2 * np.pi * xi * gap ** (2 - alpha) / (alpha - 1)  # per plate area (unit plate)
    assert res.energy == pytest.approx(energy, rel=0.01)


def _curved_pair(n: int, depth: int, cutoff: float = 2.0, taper: float = 0.0):
    """Two facing sheets curved with z = +-0.25 (x^2 + y^2), 0.1 apart (the default cutoff
    keeps all pairs; ``cutoff`` 0.3 with ``taper`` puts many pairs in the taper)."""
    x, c = two_sheets(n, 1.0, 0.1, order=2, bend=0.5, offset=0.013)
    mesh = _mesh(x, c)
    ct = TangentPointContact(mesh, ContactParams(xi=1.0, depth=depth, cutoff=cutoff,
                                                 flag_pressure=50.0, taper=taper))
    res = ct.evaluate()
    return mesh, ct, res, [f.copy() for f in ct.last_flags]


@pytest.mark.parametrize("depth,cutoff,taper", [(0, 2.0, 0.0), (1, 2.0, 0.0), (2, 2.0, 0.0),
                                                (1, 0.3, 0.5)])
def test_force_is_exact_gradient_with_frozen_normals(depth, cutoff, taper):
    """Taylor test: the force is the exact position gradient of E_c at fixed normals/weights
    (also with the kernel tapered to zero at r_c)."""
    mesh, ct, res, flags = _curved_pair(8, depth, cutoff, taper)
    assert depth == 0 or flags[0].any()
    X = mesh.geometry.x
    x0 = X.copy()
    direction = np.random.default_rng(0).standard_normal(X.shape)
    slope = float(np.sum(res.node_grad * direction))
    errors = []
    for h in (1e-3, 5e-4, 2.5e-4):
        X[:] = x0 + h * direction
        e = ct.evaluate(flags=flags, frozen=True).energy
        errors.append(abs(e - res.energy - h * slope))
    X[:] = x0
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(rates > 1.9), (errors, rates)


@pytest.mark.parametrize("depth", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_force_vs_full_gradient_on_curved_sheets(depth):
    """Against the full finite-difference gradient (normals and weights recomputed).

    The neglected normal/weight variation is zero for translations, and a few percent for
    bending and rotating one of two curved sheets (numbers in docs/formulation.md).
    """
    mesh, ct, res, flags = _curved_pair(12, depth)
    X = mesh.geometry.x
    x0 = X.copy()
    up = X[:, 2] > 0
    moves = {}
    for name, cap in (("z", 1e-8), ("x", 1e-8), ("bump", 0.04), ("rotation", 0.05)):
        d = np.zeros_like(X)
        if name == "z":
            d[up, 2] = 1.0
        elif name == "x":
            d[up, 0] = 1.0
        elif name == "bump":
            d[up, 2] = np.cos(np.pi * X[up, 0]) * np.cos(np.pi * X[up, 1])
        else:
            d[up, 0], d[up, 2] = -X[up, 2], X[up, 0]
        h = 1e-6
        X[:] = x0 + h * d
        ep = ct.evaluate(flags=flags).energy
        X[:] = x0 - h * d
        em = ct.evaluate(flags=flags).energy
        X[:] = x0
        fd = (ep - em) / (2 * h)
        moves[name] = abs(np.sum(res.node_grad * d) - fd) / abs(fd)
        assert moves[name] < cap, moves


def _rest_gap(n, depth, gap, load_factor=1.0, steps=250):
    """Overdamped rigid plate pushed onto the floor by a constant load: final and least gap."""
    P = 1.0
    xi = xi_for_gap(P, 4.0, gap)
    mesh, plate = _plate_over_floor(n, 4 * gap)
    s_flag = 2.0 / n
    ct = TangentPointContact(mesh, ContactParams(xi=xi, depth=depth, cutoff=0.2,
                                                 flag_pressure=flat_sheet_pressure(xi, 3.0,
                                                                                   s_flag)))
    X = mesh.geometry.x
    z0 = X[plate, 2].mean() - 4 * gap
    dt = 0.1 * gap / (load_factor * P)
    history = []
    for _ in range(steps):
        res = ct.evaluate()
        fz = -res.node_grad[plate, 2].sum() - load_factor * P
        X[plate, 2] += dt * fz
        history.append(X[plate, 2].mean() - z0)
    return history[-1], min(history), res


@pytest.mark.parametrize("depth", [0, 1, pytest.param(2, marks=pytest.mark.slow)])
def test_plate_rests_at_the_gap_set_by_load_and_xi(depth):
    """Two sheets driven together stop at the designed gap (2 point spacings), never crossing."""
    n = 12
    gap = 2.0 / n / 2**depth
    final, least, res = _rest_gap(n, depth, gap)
    assert final == pytest.approx(gap, rel=0.02)
    assert least > 0.98 * gap
    assert (res.nflagged > 0) == (depth > 0)


@pytest.mark.slow  # 30 s; the default run keeps the designed-gap test above
def test_plate_under_twice_the_load_rests_closer():
    """Twice the load: the gap shrinks by 2^(1/3) (alpha = 4) and the sheets still hold."""
    n, depth = 12, 1
    gap = 2.0 / n / 2**depth
    final, least, _ = _rest_gap(n, depth, gap, load_factor=2.0, steps=400)
    assert final == pytest.approx(gap / 2 ** (1 / 3), rel=0.05)
    assert least > 0.7 * gap


def test_smooth_sphere_flags_nothing():
    """Far from contact the detection pass flags no face (the refinement is skipped)."""
    x, c = sphere_arrays(800, 2)
    mesh = _mesh(x, c)
    xi = xi_for_gap(16 * np.pi, 4.0, 0.07)
    res = TangentPointContact(mesh, ContactParams(
        xi=xi, depth=1, flag_pressure=flat_sheet_pressure(xi, 3.0, 0.27))).evaluate()
    assert res.nflagged == 0
    assert res.max_pressure < 1e-3 * 16 * np.pi


def test_bad_parameters():
    with pytest.raises(ValueError, match="xi"):
        ContactParams(xi=-1.0)
    with pytest.raises(ValueError, match="depth"):
        ContactParams(xi=1.0, depth=7)
    with pytest.raises(ValueError, match="exponents"):
        ContactParams(xi=1.0, alpha=2.0)


# ---------------------------------------------------------------- linearised (implicit) contact
@pytest.mark.parametrize("alpha,tapered", [(3.0, None), (4.0, None), (4.0, (2.5, 0.6))])
def test_kernel_hessian_matches_gradient_differences(alpha, tapered):
    """The closed-form Hessian of K = |nu.d|^alpha / |d|^(2 alpha) (or of K phi(|d|) with the
    cutoff taper, most of the points inside it) against central differences of its gradient
    (the kernel of the force)."""
    rng = np.random.default_rng(3)
    d = rng.normal(size=(50, 3))
    if tapered is not None:  # |d| in (0.8, 2.4): the taper is 1 below 1.0, 0 above 2.5
        d *= (rng.uniform(0.8, 2.4, size=50) / np.linalg.norm(d, axis=1))[:, None]
    nu = rng.normal(size=(50, 3))
    nu /= np.linalg.norm(nu, axis=1)[:, None]

    def grad(dd):
        s = np.einsum("ij,ij->i", nu, dd)
        r2 = np.einsum("ij,ij->i", dd, dd)
        K = np.abs(s) ** alpha / r2**alpha
        g = alpha * s[:, None] * np.abs(s[:, None]) ** (alpha - 2) / r2[:, None] ** alpha * nu \
            - 2 * alpha * (K / r2)[:, None] * dd
        if tapered is None:
            return g
        phi, dphi, _ = mcontact.taper(np.sqrt(r2), *tapered)
        return phi[:, None] * g + (K * dphi / np.sqrt(r2))[:, None] * dd

    H = mcontact._kernel_hessian(d, nu, alpha, tapered)
    eps = 1e-6
    fd = np.stack([(grad(d + eps * np.eye(3)[k]) - grad(d - eps * np.eye(3)[k])) / (2 * eps)
                   for k in range(3)], axis=2)
    assert np.abs(H - fd).max() < 1e-7 * np.abs(H).max()


def test_taper_is_a_c2_step_to_zero_at_the_cutoff():
    """phi = 1 inside (1 - width) r_c, 0 from r_c on, with phi' and phi'' its derivatives
    (central differences) and both zero at the two ends of the taper."""
    r = np.linspace(0.5, 2.5, 2001)
    phi, dphi, ddphi = mcontact.taper(r, 2.0, 0.4)
    assert np.all(phi[r <= 1.2] == 1.0) and np.all(phi[r >= 2.0] == 0.0)
    assert np.all(np.diff(phi) <= 0.0)
    h = 1e-6
    for f, df in ((0, dphi), (1, ddphi)):
        fd = (mcontact.taper(r + h, 2.0, 0.4)[f] - mcontact.taper(r - h, 2.0, 0.4)[f]) / (2 * h)
        assert np.abs(fd - df).max() < 1e-5 * np.abs(df).max()
    ends = mcontact.taper(np.array([1.2, 2.0]), 2.0, 0.4)
    assert np.abs(ends[1]).max() == 0.0 and np.abs(ends[2]).max() == 0.0
    with pytest.raises(ValueError, match="taper"):
        ContactParams(xi=1.0, taper=1.0)


def test_psd_part_in_closed_form_matches_eigh():
    """The 2x2-plane closed form of the positive part equals the eigendecomposition, also for
    nu parallel and antiparallel to d."""
    rng = np.random.default_rng(4)
    d = rng.normal(size=(400, 3))
    nu = rng.normal(size=(400, 3))
    nu[:4] = d[:4]
    nu[4:8] = -d[4:8]
    nu /= np.linalg.norm(nu, axis=1)[:, None]
    coef = np.stack(mcontact._hessian_coefficients(d, nu, 4.0), axis=1)
    coef *= rng.uniform(-1.0, 2.0, size=coef.shape)  # also indefinite and negative blocks
    a, b, c, e = coef.T
    nd = nu[:, :, None] * d[:, None, :]
    H = (a[:, None, None] * nu[:, :, None] * nu[:, None, :] + b[:, None, None] * (nd + nd.mT)
         + c[:, None, None] * d[:, :, None] * d[:, None, :] + e[:, None, None] * np.eye(3))
    lam, vec = np.linalg.eigh(H)
    ref = np.einsum("mik,mk,mjk->mij", vec, np.maximum(lam, 0.0), vec)
    got = mcontact._psd_hessian(coef, d, nu)
    assert np.abs(got - ref).max() < 1e-12 * np.abs(ref).max()
    assert np.linalg.eigvalsh(got).min() > -1e-12 * np.abs(ref).max()


@pytest.mark.parametrize("depth,cutoff,taper", [(0, 2.0, 0.0), (1, 2.0, 0.0), (1, 0.3, 0.5)])
def test_stiffness_is_the_derivative_of_the_force(depth, cutoff, taper):
    """Pushing one sheet toward the other: the exact stiffness times the push equals the change
    of the node gradient (frozen normals and subdivision, also with the tapered kernel); its
    positive part is symmetric, semi-definite and at least as stiff along the push."""
    mesh, ct, res, flags = _curved_pair(8, depth, cutoff, taper)
    X = mesh.geometry.x
    n = len(X)
    ct.set_node_rows(np.arange(3 * n).reshape(n, 3))
    ct.evaluate(flags=flags)

    def matrix(positive):
        rows, cols, vals = ct.stiffness(rel_cut=0.0, positive=positive)
        return scipy.sparse.coo_matrix((vals, (rows, cols)), shape=(3 * n, 3 * n)).toarray()

    H, Hp = matrix(False), matrix(True)
    top = X[:, 2] > np.median(X[:, 2])
    move = np.zeros_like(X)
    move[top, 2] = -1.0  # the upper sheet toward the lower one
    x0 = X.copy()
    eps = 1e-6
    g = []
    for sgn in (1.0, -1.0):
        X[:] = x0 + sgn * eps * move
        g.append(ct.evaluate(flags=flags, frozen=True).node_grad)
    X[:] = x0
    fd = ((g[0] - g[1]) / (2 * eps)).ravel()
    m = move.ravel()
    assert np.linalg.norm(H @ m - fd) < 1e-6 * np.linalg.norm(fd)
    assert np.abs(Hp - Hp.T).max() < 1e-12 * np.abs(Hp).max()
    assert np.linalg.eigvalsh(Hp).min() > -1e-10 * np.abs(Hp).max()
    assert m @ Hp @ m >= m @ H @ m > 0


def test_held_contact_set_is_continuous_across_the_cutoff():
    """``evaluate(hold=held())`` keeps the pairs and the subdivision of the base state: under a
    dilation (alpha = 4: E_c is scale invariant) the held energy is unchanged while pairs leave
    the cutoff of a fresh evaluation, and its Taylor remainder along the dilation is second
    order (the error estimate of a step relies on both, membrane_fem/simulation.py)."""
    x, c = two_sheets(8, 1.0, 0.1, order=2, bend=0.5, offset=0.013)
    mesh = _mesh(x, c)
    ct = TangentPointContact(mesh, ContactParams(xi=1.0, depth=1, cutoff=0.3, flag_pressure=50.0))
    base = ct.evaluate()
    held = ct.held()
    assert held.flags[0].any() and len(held.pair_keys) == base.npairs
    X = mesh.geometry.x
    x0 = X.copy()
    X[:] = 1.01 * x0
    fresh = ct.evaluate(flags=held.flags)
    kept = ct.evaluate(hold=held)
    assert kept.npairs == base.npairs > fresh.npairs
    assert abs(kept.energy - base.energy) < 1e-12 * base.energy
    assert abs(fresh.energy - base.energy) > 1e-6 * base.energy
    # Taylor test along the dilation at frozen normals and weights, pairs held
    X[:] = x0
    ct.evaluate(hold=held)
    slope = float(np.sum(base.node_grad * x0))
    hs = (4e-3, 2e-3, 1e-3)
    errors = []
    for h in hs:
        X[:] = (1 + h) * x0
        errors.append(abs(ct.evaluate(hold=held, frozen=True).energy - base.energy - h * slope))
    jumps = []
    for h in hs:
        X[:] = (1 + h) * x0
        jumps.append(base.npairs - ct.evaluate(flags=held.flags).npairs)
    X[:] = x0
    assert min(jumps) > 0  # every h moves pairs across r_c
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(rates - 2.0) < 0.2), rates


def test_tapered_pairs_cross_the_cutoff_without_a_jump():
    """With the taper a pair brings no energy as it crosses r_c: under a dilation that moves
    pairs out of the cutoff, a fresh evaluation (pairs detected again) gives the energy of the
    held pair set to round-off; without the taper the two differ (the jump the taper removes,
    test above)."""
    x, c = two_sheets(8, 1.0, 0.1, order=2, bend=0.5, offset=0.013)
    mesh = _mesh(x, c)
    ct = TangentPointContact(mesh, ContactParams(xi=1.0, depth=1, cutoff=0.3, flag_pressure=50.0,
                                                 taper=0.5))
    base = ct.evaluate()
    held = ct.held()
    X = mesh.geometry.x
    x0 = X.copy()
    X[:] = 1.01 * x0
    fresh = ct.evaluate(flags=held.flags)
    kept = ct.evaluate(hold=held)
    X[:] = x0
    assert kept.npairs == base.npairs > fresh.npairs
    assert abs(fresh.energy - kept.energy) < 1e-12 * kept.energy
    assert abs(kept.energy - base.energy) > 1e-4 * base.energy  # the taper is felt


def test_held_pairs_by_index_equal_the_pairs_matched_by_key():
    """A held evaluation whose points have the held keys takes the pairs by index; the result
    is that of matching the pairs' keys (the path of a changed point set)."""
    x, c = two_sheets(8, 1.0, 0.1, order=2, bend=0.5, offset=0.013)
    mesh = _mesh(x, c)
    ct = TangentPointContact(mesh, ContactParams(xi=1.0, depth=1, cutoff=0.3, flag_pressure=50.0))
    ct.evaluate()
    held = ct.held()
    assert held.pairs is not None and held.flags[0].any()
    by_key = mcontact.ContactSet(flags=held.flags, pair_keys=held.pair_keys)
    X = mesh.geometry.x
    X[:] += 0.01 * np.random.default_rng(5).standard_normal(X.shape)
    a, b = ct.evaluate(hold=held), ct.evaluate(hold=by_key)
    assert a.npairs == b.npairs == len(held.pair_keys)
    assert a.energy == b.energy and np.array_equal(a.node_grad, b.node_grad)


def test_deeper_levels_flag_only_closer_sheets():
    """Level l flags where the detection force is that of sheets flag_distance / 2^l apart: a
    plate between flag_distance / 2 and flag_distance over a floor is split once at depth 2, a
    plate closer than flag_distance / 2 twice."""
    xi, flag_distance = 1e-5, 0.1
    counts = {}
    for gap in (0.07, 0.035):
        mesh, _ = _plate_over_floor(16, gap)
        for depth in (1, 2):
            params = ContactParams(xi=xi, cutoff=0.12, depth=depth,
                                   flag_pressure=flat_sheet_pressure(xi, 3.0, flag_distance))
            counts[gap, depth] = TangentPointContact(mesh, params).evaluate().npoints
    assert counts[0.07, 2] == counts[0.07, 1]
    assert counts[0.035, 2] > counts[0.035, 1]
