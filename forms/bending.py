"""Helfrich bending E_b = kappa_b int H^2 dA with a curvature-vector auxiliary (Dziuk 2008).

The discrete curvature vector kappa_h in K_h (P1 or P2 vectors) is the weak Laplace-Beltrami of
the position, int kappa_h . eta + int grad_G X : grad_G eta = 0 (so kappa = -2 H n, H = 1/R on a
sphere), and E_b,h = (kappa_b/4) int |kappa_h|^2. With psi = -kappa_b kappa_h / 2 the Lagrangian

    L(X; kappa, psi) = (kappa_b/4) int |kappa|^2 + int kappa . psi + int grad_G X : grad_G psi

is stationary in kappa and psi, so dE_b,h/dX [w] = d_X L [w] at fixed (kappa, psi): the shape
derivative (ufl.derivative w.r.t. SpatialCoordinate) of L is the exact discrete bending force.

Linearly implicit stabilisation (Barrett-Garcke-Nurnberg style): the new curvature kappa^{n+1}
is an unknown tied to the new position X + dt v,
    int kappa^{n+1} . eta + dt int grad v : grad eta = - int grad X^n : grad eta,
and the leading part -(kappa_b/2) int grad kappa^n : grad w of dE_b[w] is taken at kappa^{n+1}.
This adds dt (kappa_b/2) K M^-1 K (positive semi-definite) to the velocity operator.
"""

from __future__ import annotations

import ufl


def curvature_lhs(k, eta, dx) -> ufl.Form:
    """Mass form int k . eta of the curvature auxiliary."""
    return ufl.inner(k, eta) * dx


def curvature_rhs(mesh, eta, dx) -> ufl.Form:
    """-int grad_G X : grad_G eta, so that M kappa = -K X, i.e. kappa = Delta_G X."""
    X = ufl.SpatialCoordinate(mesh)
    return -ufl.inner(ufl.grad(X), ufl.grad(eta)) * dx


def bending_energy(kappa, kappa_b: float, dx) -> ufl.Form:
    """E_b,h = (kappa_b / 4) int |kappa_h|^2 dA (= kappa_b int H^2 dA)."""
    return 0.25 * kappa_b * ufl.inner(kappa, kappa) * dx


def bending_force(mesh, kappa, kappa_b: float, w, dx) -> ufl.Form:
    """dE_b,h[w]: shape derivative of the Lagrangian at psi = -kappa_b kappa / 2 (exact)."""
    X = ufl.SpatialCoordinate(mesh)
    psi = -0.5 * kappa_b * kappa
    lagrangian = (
        bending_energy(kappa, kappa_b, dx)
        + ufl.inner(kappa, psi) * dx
        + ufl.inner(ufl.grad(X), ufl.grad(psi)) * dx
    )
    return ufl.derivative(lagrangian, X, w)


def implicit_blocks(mesh, v, w, k, eta, kappa_n, kappa_b: float, dt, theta: float, dx):
    """Blocks of the linearly implicit bending term in the saddle system (symmetric form).

    Returns ``(a_vk, a_kv, a_kk, L_v, L_k)`` with unknown kappa^{n+1} = k:
      a_vk = -theta kappa_b/2 int grad k : grad w      (momentum row, curvature column)
      a_kv = -theta kappa_b/2 int grad v : grad eta    (curvature row, velocity column)
      a_kk = -kappa_b/(2 dt) int k . eta
      L_v  = -theta kappa_b/2 int grad kappa^n : grad w   (moved to the right-hand side)
      L_k  =  kappa_b/(2 dt) int grad X : grad eta
    With theta = 0 the bending force is fully explicit and kappa^{n+1} = kappa^n: the coupling
    blocks and L_v are then ``None`` (an all-zero form cannot be compiled).
    """
    X = ufl.SpatialCoordinate(mesh)
    c = 0.5 * kappa_b
    a_kk = -(c / dt) * ufl.inner(k, eta) * dx
    L_k = (c / dt) * ufl.inner(ufl.grad(X), ufl.grad(eta)) * dx
    if theta == 0.0:
        return None, None, a_kk, None, L_k
    a_vk = -theta * c * ufl.inner(ufl.grad(k), ufl.grad(w)) * dx
    a_kv = -theta * c * ufl.inner(ufl.grad(v), ufl.grad(eta)) * dx
    L_v = -theta * c * ufl.inner(ufl.grad(kappa_n), ufl.grad(w)) * dx
    return a_vk, a_kv, a_kk, L_v, L_k


def history_rhs(v_hist, eta, kappa_b: float, dx) -> ufl.Form:
    """-kappa_b/2 int grad v_hist : grad eta: the curvature row's term when the new position is
    X + dt_c (v - v_hist) rather than X + dt_c v (the BDF2 scheme solves on the extrapolated
    shape X* and moves to X* + beta dt (v - v_hist), docs/formulation.md)."""
    return -0.5 * kappa_b * ufl.inner(ufl.grad(v_hist), ufl.grad(eta)) * dx
