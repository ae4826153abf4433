"""Surface geometry in UFL: measure, outward normal, tangential projector, area, volume.

The mesh is a closed triangulated surface (P1 or P2 geometry) whose cell orientation is checked to
be outward (meshes.check), so ``ufl.CellNormal`` is the outward unit normal n. On a manifold mesh
``ufl.grad`` is the tangential gradient grad_G f = (grad f) P, and ``ufl.div`` is div_G.
"""

from __future__ import annotations

import ufl


def measure(mesh, degree: int) -> ufl.Measure:
    """Surface measure with a fixed quadrature degree.

    One rule is used for every form, so shape derivatives (taken through the reference map) are the
    exact derivatives of the quadrature-evaluated discrete energies.
    """
    return ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": degree})


def normal(mesh):
    """Outward unit normal of the (curved) cell."""
    return ufl.CellNormal(mesh)


def projector(n):
    """Tangential projector P = I - n (x) n."""
    return ufl.Identity(3) - ufl.outer(n, n)


def strain_rate(v, n):
    """Surface rate of strain E(v) = P sym(grad_G v) P of a full 3-vector velocity field v."""
    P = projector(n)
    return P * ufl.sym(ufl.grad(v)) * P


def area(dx) -> ufl.Form:
    """Surface area |Gamma_h|."""
    return 1.0 * dx


def volume(mesh, dx) -> ufl.Form:
    """Enclosed volume V = (1/3) int X . n dA.

    By the divergence theorem; exact for the discrete surface.
    """
    X = ufl.SpatialCoordinate(mesh)
    return ufl.dot(X, normal(mesh)) / 3.0 * dx


def rigid_modes(mesh) -> list:
    """The six rigid velocity fields: three translations e_i and three rotations e_i x X."""
    X = ufl.SpatialCoordinate(mesh)
    e = [ufl.as_vector([1.0 if i == j else 0.0 for j in range(3)]) for i in range(3)]
    return e + [ufl.cross(ei, X) for ei in e]
