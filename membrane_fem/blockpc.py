"""The block preconditioner of ``solver.linear = "iterative"``: FGMRES on the bordered system,
preconditioned by nested PETSc fieldsplits (docs/formulation.md, "The iterative solver").

The unknowns split into the curvature kappa (block -c/dt M) and the rest s = (v, lambda, mu).
The outer split eliminates kappa with the diagonal of M (``fieldsplit_k_``: Jacobi), which
leaves on s the saddle system

    [ A + c dt K D^-1 K   B^T   Z ]
    [ B                   0     0 ]      (D = diag M; c = kappa_b / 2)
    [ Z^T                 0     0 ]

assembled here as ``S_p`` (with gamma_r diag(M_v) added to the velocity block: the rigid
translations are in its kernel, and AMG needs a coercive block). Its own fieldsplit
(``fieldsplit_s_``) puts the velocity first: smoothed-aggregation AMG (GAMG, the rigid modes as
near-nullspace, nodal blocks of 3) inside a few CG iterations, and for (lambda, mu) the explicit
approximate inverse of their Schur complement,

    S_lambda^-1 ~ -(alpha mu M_L^-1 + c dt M_L^-1 K_p M_L^-1),   S_mu^-1 ~ -gamma_r G^-1,

with M_L the lumped P1 mass, K_p the P1 stiffness and G the Gram matrix of the rigid modes,
applied as a matrix (``pc_type mat``). Every piece has an options prefix under ``mf_stokes_``.
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from membrane_fem import _backend

# isort: split

import dolfinx.fem.petsc as fpetsc
import ufl
from dolfinx import fem
from petsc4py import PETSc

#: Options (relative to the solver's prefix) the preconditioner is built with unless the user
#: set them: the outer Krylov method and every nested split.
DEFAULTS = {
    "ksp_type": "fgmres", "ksp_rtol": 1e-13, "ksp_atol": 1e-300, "ksp_max_it": 3000,
    "ksp_gmres_restart": 100,
    "pc_fieldsplit_schur_fact_type": "full",
    "fieldsplit_k_ksp_type": "preonly", "fieldsplit_k_pc_type": "jacobi",
    "fieldsplit_s_ksp_type": "preonly",
    "fieldsplit_s_pc_fieldsplit_schur_fact_type": "upper",
    "fieldsplit_s_fieldsplit_v_ksp_type": "cg", "fieldsplit_s_fieldsplit_v_ksp_max_it": 3,
    "fieldsplit_s_fieldsplit_v_ksp_norm_type": "none",
    "fieldsplit_s_fieldsplit_v_pc_type": "gamg",
    "fieldsplit_s_fieldsplit_v_pc_gamg_threshold": 0.02,
    "fieldsplit_s_fieldsplit_lm_ksp_type": "preonly",
    "fieldsplit_s_fieldsplit_lm_pc_type": "mat",
}
#: gamma_r: the coercivity added to the velocity block (units mu / R^2), and alpha: the
#: viscous scale of the tension's Schur complement (measured best of 0.5-4 at 3230 vertices).
REGULARISATION = 1.0
ALPHA = 2.0


class BlockPreconditioner:
    """Builds the FGMRES solver with the nested fieldsplit preconditioner for one matrix.

    Args:
        solver: The :class:`membrane_fem.solver.MembraneSolver` (its spaces, measure, rows of
            each field in the bordered matrix and the rigid-mode columns).
        prefix: The options prefix (``mf_stokes_``).
    """

    def __init__(self, solver, prefix: str) -> None:
        self.solver, self.prefix = solver, prefix
        self.comm = solver.comm
        V, Q = solver.V, solver.Q
        dx = solver.dx
        u, w = ufl.TrialFunction(V), ufl.TestFunction(V)
        p, q = ufl.TrialFunction(Q), ufl.TestFunction(Q)
        self._mv_form = fem.form(ufl.inner(u, w) * dx)
        self._kp_form = fem.form(ufl.inner(ufl.grad(p), ufl.grad(q)) * dx)
        self._mq_form = fem.form(q * dx)
        self._Mv = fpetsc.create_matrix(self._mv_form)
        self._Kp = fpetsc.create_matrix(self._kp_form)
        self._mq = fpetsc.create_vector(Q)
        self._keep: list = []  # the matrices the current KSP refers to
        self._rows = self._field_rows()  # fixed for the solver's mesh

    # -- index sets -----------------------------------------------------------------------
    def _field_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Global rows of v, lambda, kappa and the border multipliers (owned by this rank)."""
        s = self.solver
        rs = s._row_start
        rows = [(s.vel_rows + rs).astype(PETSc.IntType)]
        for k in (1, 2):
            ones = [fem.Function(s.V), fem.Function(s.Q), fem.Function(s.K)]
            ones[k].x.array[:] = 1.0
            mask = s.b.duplicate()
            fpetsc.assign(ones, mask)
            rows.append(np.flatnonzero(mask.getArray(readonly=True) != 0.0)
                        .astype(PETSc.IntType) + rs)
            mask.destroy()
        last = self.comm.size - 1
        mult = (np.arange(s.N, s.N + s.nborder, dtype=PETSc.IntType) if self.comm.rank == last
                else np.zeros(0, dtype=PETSc.IntType))
        return rows[0], rows[1], rows[2], mult

    def _is(self, rows: np.ndarray, bs: int = 1) -> PETSc.IS:
        iset = PETSc.IS().createGeneral(rows.astype(PETSc.IntType), comm=self.comm)
        if bs > 1:
            iset.setBlockSize(bs)
        return iset

    # -- the assembled approximations -----------------------------------------------------
    def _schur_kappa(self, pmat: PETSc.Mat, is_k: PETSc.IS, is_s: PETSc.IS,
                     pos_v: np.ndarray) -> PETSc.Mat:
        """S_p = A_ss - A_sk diag(A_kk)^-1 A_ks + gamma_r diag(M_v) on the velocity rows."""
        A_kk = pmat.createSubMatrix(is_k, is_k)
        A_sk = pmat.createSubMatrix(is_s, is_k)
        A_ks = pmat.createSubMatrix(is_k, is_s)
        Sp = pmat.createSubMatrix(is_s, is_s)
        d = A_kk.getDiagonal()
        d.reciprocal()
        A_sk.diagonalScale(None, d)
        prod = A_sk.matMult(A_ks)
        Sp.axpy(-1.0, prod, PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        for m in (A_kk, A_sk, A_ks, prod, d):
            m.destroy()
        self._Mv.zeroEntries()
        fpetsc.assemble_matrix(self._Mv, self._mv_form)
        self._Mv.assemble()
        dv = self._Mv.getDiagonal()
        reg = PETSc.Mat().create(self.comm)
        reg.setSizes(Sp.getSizes())
        reg.setType(PETSc.Mat.Type.AIJ)
        reg.setPreallocationCOO(pos_v, pos_v)
        reg.setValuesCOO(REGULARISATION * self.solver.mu * dv.getArray(readonly=True))
        reg.assemble()
        Sp.axpy(1.0, reg, PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        reg.destroy()
        dv.destroy()
        return Sp

    def _rigid_modes(self) -> np.ndarray:
        """The six rigid modes at the owned velocity dofs, shape (3 n_own, 6)."""
        V = self.solver.V
        x = V.tabulate_dof_coordinates()[: V.dofmap.index_map.size_local]
        modes = []
        for i in range(3):
            m = np.zeros_like(x)
            m[:, i] = 1.0
            modes.append(m.ravel())
        for i in range(3):
            e = np.zeros(3)
            e[i] = 1.0
            modes.append(np.cross(e, x).ravel())
        return np.stack(modes, axis=1)

    def _schur_tension(self, dt: float, modes: np.ndarray, dvel: np.ndarray) -> PETSc.Mat:
        """The approximate inverse of the (lambda, mu) Schur complement, assembled in the
        split's numbering (the Q dofs, then the border multipliers on the last rank). With the
        solute law's pressure row (z^T v - dp / (dt [p]') = ...) its entry is 1 / S_pp,
        S_pp = -1 / (dt [p]') - z^T diag(S_p,vv)^-1 z (``dvel``: that diagonal on the owned
        velocity rows)."""
        s = self.solver
        c = 0.5 * s.kappa_b
        self._Kp.zeroEntries()
        fpetsc.assemble_matrix(self._Kp, self._kp_form)
        self._Kp.assemble()
        with self._mq.localForm() as loc:
            loc.set(0.0)
        fpetsc.assemble_vector(self._mq, self._mq_form)
        self._mq.ghostUpdate(PETSc.InsertMode.ADD, PETSc.ScatterMode.REVERSE)
        mi = self._mq.copy()
        mi.reciprocal()
        K = self._Kp.copy()
        K.diagonalScale(mi, mi)
        ai, aj, av = K.getValuesCSR()
        qs, qe = K.getOwnershipRange()
        nq = K.getSize()[0]
        own = np.arange(qs, qe, dtype=PETSc.IntType)
        rows = [np.repeat(own, np.diff(ai)), own]
        cols = [aj.astype(PETSc.IntType), own]
        vals = [-c * dt * av, -ALPHA * s.mu * mi.getArray(readonly=True)]
        K.destroy()
        mi.destroy()
        # G = r^T M r from the solver's mass-weighted rigid columns (int r_k . w)
        cols_z = s._geometry_vectors[0]
        zc = np.stack(cols_z[:6], axis=1)[: len(modes)]
        G = self.comm.allreduce(modes.T @ zc, op=MPI.SUM)
        nb = s.nborder
        s_pp = 0.0
        if s.implicit_pressure:
            z = cols_z[6][: len(dvel)]
            s_pp = -1.0 / (dt * s._dp_dv) - self.comm.allreduce(float(np.sum(z * z / dvel)),
                                                                 op=MPI.SUM)
        last = self.comm.size - 1
        extra = 0
        if self.comm.rank == last:
            extra = nb
            idx = np.arange(nq, nq + nb, dtype=PETSc.IntType)
            rows.append(np.repeat(idx, nb))
            cols.append(np.tile(idx, nb))
            # fixed modes: -gamma_r mu G^-1; a free mode's multiplier row is 1 mu_k = 0
            fixed = s.fixed_modes
            ginv = np.zeros((nb, nb))
            ginv[:6, :6] = np.diag(np.where(fixed, 0.0, 1.0))
            ginv[np.ix_(fixed, fixed)] = -REGULARISATION * s.mu * np.linalg.inv(
                G[np.ix_(fixed, fixed)])
            if s.implicit_pressure:
                ginv[6, 6] = 1.0 / s_pp
            vals.append(ginv.ravel())
        P = PETSc.Mat().create(self.comm)
        n = (qe - qs) + extra
        P.setSizes(((n, nq + nb), (n, nq + nb)))
        P.setType(PETSc.Mat.Type.AIJ)
        P.setPreallocationCOO(np.concatenate(rows), np.concatenate(cols))
        P.setValuesCOO(np.concatenate(vals).astype(PETSc.ScalarType))
        P.assemble()
        return P

    # -- the solver -----------------------------------------------------------------------
    def make_ksp(self, pmat: PETSc.Mat, dt: float) -> PETSc.KSP:
        """A KSP on ``pmat`` (the bordered matrix, or it + dt H) with the block preconditioner
        built from it; its operator may be replaced later (a reused preconditioner)."""
        for m in self._keep:
            m.destroy()
        iv, il, ik, im = self._rows
        is_k = self._is(ik)
        s_rows = np.sort(np.concatenate([iv, il, im]))
        is_s = self._is(s_rows)
        so = self.comm.exscan(len(s_rows)) or 0
        pos_v = (np.searchsorted(s_rows, iv) + so).astype(PETSc.IntType)
        pos_lm = (np.searchsorted(s_rows, np.concatenate([il, im])) + so).astype(PETSc.IntType)
        modes = self._rigid_modes()
        Sp = self._schur_kappa(pmat, is_k, is_s, pos_v)
        diag = Sp.getDiagonal()
        dvel = diag.getArray(readonly=True)[pos_v - so].copy()
        diag.destroy()
        Plm = self._schur_tension(dt, modes, dvel)
        is_v, is_lm = self._is(pos_v, bs=3), self._is(pos_lm)
        near = []
        for j in range(modes.shape[1]):  # orthonormal near-nullspace of the velocity block
            vec = PETSc.Vec().createMPI((len(pos_v), PETSc.DECIDE), comm=self.comm)
            vec.getArray()[:] = modes[:, j]
            for u in near:
                vec.axpy(-vec.dot(u), u)
            vec.normalize()
            near.append(vec)
        nullsp = PETSc.NullSpace().create(vectors=near, comm=self.comm)
        is_v.compose("nearnullspace", nullsp)
        opts = PETSc.Options()
        inner = self.prefix + "fieldsplit_s_pc_type"
        own_inner = not opts.hasName(inner) or opts.getString(inner) == "fieldsplit"
        with _backend.option_defaults(self.prefix, DEFAULTS):
            ksp = PETSc.KSP().create(self.comm)
            ksp.setOptionsPrefix(self.prefix)
            ksp.setOperators(pmat, pmat)
            pc = ksp.getPC()
            pc.setType(PETSc.PC.Type.FIELDSPLIT)
            pc.setFieldSplitIS(("k", is_k), ("s", is_s))
            pc.setFieldSplitType(PETSc.PC.CompositeType.SCHUR)
            pc.setFieldSplitSchurPreType(PETSc.PC.FieldSplitSchurPreType.USER, Sp)
            added = own_inner and not opts.hasName(inner)
            if own_inner:
                opts[inner] = "none"  # configured below, once the split exists
            ksp.setFromOptions()
            ksp.setInitialGuessNonzero(True)
            pc.setUp()
            if added:
                opts.delValue(inner)
            if own_inner:
                pcs = pc.getFieldSplitSubKSP()[1].getPC()
                pcs.setType(PETSc.PC.Type.FIELDSPLIT)
                pcs.setFieldSplitIS(("v", is_v), ("lm", is_lm))
                pcs.setFieldSplitType(PETSc.PC.CompositeType.SCHUR)
                pcs.setFieldSplitSchurPreType(PETSc.PC.FieldSplitSchurPreType.USER, Plm)
                pcs.setFromOptions()
                pcs.setUp()
        self._keep = [Sp, Plm, is_k, is_s, is_v, is_lm, nullsp, *near]
        return ksp
