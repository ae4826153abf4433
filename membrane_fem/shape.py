"""Static shape quantities of a surface mesh: area, volume, bending energy (no dynamics).

Used by the geometry convergence tests and the benchmarks; the same forms as the solver.
"""

from __future__ import annotations

from membrane_fem import _backend  # noqa: F401

# isort: split

import dolfinx.fem.petsc as fpetsc
import ufl
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

import forms.bending as fb
import forms.geometry as fg
from membrane_fem.geometry import geometry_order


def shape_quantities(mesh, *, curvature_degree: int | None = None,
                     quadrature_degree: int | None = None, kappa_b: float = 1.0) -> dict:
    """Area, enclosed volume and discrete bending energy (kappa_b/4) int |kappa_h|^2 of ``mesh``.

    Args:
        mesh: Closed surface mesh (P1 or P2 geometry).
        curvature_degree: Degree of the curvature auxiliary (default: the geometry order).
        quadrature_degree: Quadrature degree (default 6 for P2, 4 for P1 geometry).
        kappa_b: Bending modulus.
    """
    order = geometry_order(mesh)
    kd = curvature_degree or order
    qd = quadrature_degree or (6 if order == 2 else 4)
    dx = fg.measure(mesh, qd)
    K = fem.functionspace(mesh, ("Lagrange", kd, (3,)))
    k, eta = ufl.TrialFunction(K), ufl.TestFunction(K)
    M = fpetsc.assemble_matrix(fem.form(fb.curvature_lhs(k, eta, dx)))
    M.assemble()
    b = fpetsc.assemble_vector(fem.form(fb.curvature_rhs(mesh, eta, dx)))
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    kappa = fem.Function(K)
    ksp = PETSc.KSP().create(mesh.comm)
    ksp.setOperators(M)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("mumps")
    ksp.solve(b, kappa.x.petsc_vec)
    if ksp.getConvergedReason() <= 0:
        raise RuntimeError(f"curvature solve failed: {ksp.getConvergedReason()}")
    kappa.x.scatter_forward()

    def integrate(form):
        return mesh.comm.allreduce(fem.assemble_scalar(fem.form(form)), op=MPI.SUM)

    out = {"area": integrate(fg.area(dx)), "volume": integrate(fg.volume(mesh, dx)),
           "E_b": integrate(fb.bending_energy(kappa, kappa_b, dx))}
    for obj in (ksp, M, b):
        obj.destroy()
    return out
