"""One time step of the Onsager surface-Stokes problem: assemble, solve, check.

Unknowns at step n on the current surface X^n: velocity v (P2 vectors), tension lambda (P1) and
the new curvature vector kappa^{n+1} (P2 or P1 vectors). The discrete system (docs/formulation.md)

    D(v, w) - (lambda, div_G w) - th c (grad k, grad w)  = -dE_b^n[w] - th c (grad kappa^n, grad w)
                                                            - dE_p[w] + F_load(w) + Z mu
    -(q, div_G v)                                          = -(q, s)   (area-drift feedback)
    -c (grad v, grad eta) - c/dt (k, eta)                  = c/dt (grad X^n, grad eta)
    Z^T v                                                  = 0      (six rigid modes)

with c = kappa_b / 2 is assembled as one PETSc AIJ matrix (the blocks by native dolfinx CSR
assembly, :mod:`membrane_fem.assembly`, or dolfinx's blocked PETSc assembly, plus six border
rows/columns for the rigid-mode multipliers mu) and factorised with MUMPS LU under the options
prefix ``mf_stokes_``. The explicit curvature kappa^n (mass solve, prefix
``mf_curvature_``) is recomputed from X^n every step so that E_b and its variation are exact.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import defaultdict

import numpy as np
from mpi4py import MPI

from membrane_fem import _backend

# isort: split

import dolfinx.fem.petsc as fpetsc
import dolfinx.la.petsc as lapetsc
import ufl
from dolfinx import cpp as _cpp
from dolfinx import fem
from petsc4py import PETSc

import forms.bending as fb
import forms.dissipation as fd
import forms.geometry as fg
import forms.incompressibility as fi
import forms.osmotic as fos
import forms.permeation as fpm
import forms.pressure as fpr
from membrane_fem.assembly import BlockAssembler
from membrane_fem.blockpc import BlockPreconditioner
from membrane_fem.geometry import geometry_order, node_of_dof

STOKES_PREFIX = "mf_stokes_"
CURVATURE_PREFIX = "mf_curvature_"

_KSP_REASONS = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int)}


class SolveError(RuntimeError):
    """A linear solve that did not converge or produced non-finite values."""


#: The values of ``solver.linear``.
LINEAR_SOLVERS = ("lu", "lagged", "iterative")
LU_DEFAULTS = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
#: Lagged factorisation: GMRES preconditioned by the LU of an earlier step's matrix. The
#: relative tolerance keeps the trajectory within ~1e-9 of fresh LU every step (measured).
LAGGED_DEFAULTS = {"ksp_type": "gmres", "ksp_gmres_restart": 60, "ksp_rtol": 1e-12,
                   "ksp_atol": 1e-300, "ksp_max_it": 60, "pc_type": "lu",
                   "pc_factor_mat_solver_type": "mumps"}
#: The curvature mass matrix is well conditioned (independent of h): CG + Jacobi to 1e-13.
MASS_DEFAULTS = {"ksp_type": "cg", "pc_type": "jacobi", "ksp_rtol": 1e-13, "ksp_atol": 1e-15,
                 "ksp_max_it": 1000}


def _ksp(comm: MPI.Comm, A: PETSc.Mat, prefix: str, defaults: dict) -> PETSc.KSP:
    """A KSP with options prefix ``prefix``: ``defaults`` unless the user set that option
    (:class:`membrane_fem._backend.option_defaults`)."""
    ksp = PETSc.KSP().create(comm)
    ksp.setOperators(A)
    ksp.setOptionsPrefix(prefix)
    with _backend.option_defaults(prefix, defaults):
        ksp.setFromOptions()
    return ksp


def _check(ksp: PETSc.KSP, what: str) -> None:
    reason = ksp.getConvergedReason()
    if reason <= 0:
        raise SolveError(f"{what} solve failed: KSP reason {_KSP_REASONS.get(reason, reason)}")


def _ghost_scatter(vec: PETSc.Vec) -> None:
    lapetsc._ghost_update(vec, PETSc.InsertMode.ADD, PETSc.ScatterMode.REVERSE)


@dataclasses.dataclass
class StepRates:
    """Power terms of one solve (units kappa_b / t_c), all evaluated at X^n along v^n."""

    D: float  # the whole dissipation rate: viscous plus hydraulic
    dEb: float
    dEp: float
    dEc: float
    area_power: float = 0.0  # int lambda div_G v (= s int lambda): work on the area feedback
    D_h: float = 0.0  # its hydraulic part (1/L_p) int (v . n)^2 (finite permeability)

    @property
    def residual(self) -> float:
        return self.D + self.dEb + self.dEp + self.dEc - self.area_power


class MembraneSolver:
    """Assembles and solves the saddle-point system for (v, lambda, kappa^{n+1}).

    Args:
        mesh: Surface mesh; its coordinate element must equal the velocity element (P2).
        gamma: Osmotic parameter Gamma = [p]_0 R^3 / (16 pi kappa_b).
        reduced_volume: v* of the trapped solute (:mod:`forms.osmotic`): [p] = [p](V), with
            V_0 = :attr:`volume0`; 0: the constant jump [p]_0.
        permeability: L_p (units R^2 / mu; :mod:`forms.permeation`); inf: no hydraulic
            dissipation. Finite, it dissipates translations, which are then left free (only
            the three rotations are fixed).
        implicit_pressure: With solute and ``implicit``: the jump at the new volume,
            linearised, as a seventh border unknown; False: [p](V^n) explicit.
        dt: Time step (units t_c).
        curvature_degree: Degree of the curvature auxiliary (1 or 2).
        implicit: Treat the stiff bending part linearly implicitly (theta = 1) or explicitly.
        quadrature_degree: One quadrature degree for all forms.
        kappa_b: Bending modulus (1 in the code's units).
        mu: Surface viscosity (1 in the code's units).
        linear: ``"lu"``: a fresh MUMPS LU every solve (direct); ``"lagged"``: the LU of an
            earlier step's matrix preconditions GMRES, refactorised when the iteration count
            exceeds ``refactor_iterations`` (or a solve fails to converge); ``"iterative"``:
            FGMRES with the block preconditioner of :mod:`membrane_fem.blockpc`, rebuilt when
            the iterations exceed 1.5 times those of the first solve after its build.
        refactor_iterations: GMRES iterations above which the next step refactorises (once the
            Krylov time spent since the last factorisation exceeds half of its cost).
        assembly: ``"native"``: the matrix blocks are assembled into dolfinx CSR matrices and
            copied into the bordered matrix (:mod:`membrane_fem.assembly`), each only when the
            geometry or its constants changed; ``"petsc"``: dolfinx's blocked assembly into a
            PETSc matrix every solve (the reference; the same values to round-off).
    """

    def __init__(self, mesh, *, gamma: float, dt: float, curvature_degree: int = 2,
                 implicit: bool = True, quadrature_degree: int = 4, kappa_b: float = 1.0,
                 mu: float = 1.0, linear: str = "lu", refactor_iterations: int = 8,
                 assembly: str = "native", reduced_volume: float = 0.0,
                 permeability: float = math.inf, implicit_pressure: bool = True) -> None:
        self.mesh = mesh
        self.comm = mesh.comm
        self.gamma = float(gamma)
        if not 0.0 <= reduced_volume < 1.0:
            raise ValueError(f"reduced_volume must be in [0, 1), not {reduced_volume!r}")
        if not permeability > 0.0:
            raise ValueError("permeability must be > 0 (inf: no hydraulic resistance), "
                             f"not {permeability!r}")
        self.reduced_volume = float(reduced_volume)
        self.permeability = float(permeability)
        #: the initial volume V_0 of the solute law (set by the first pressure update if None)
        self.volume0: float | None = None
        #: the rigid modes held fixed by a multiplier (translations are free with permeation)
        self.fixed_modes = np.array([not math.isfinite(self.permeability)] * 3 + [True] * 3)
        #: [p](V) linearly implicit (with the implicit bending): [p]^{n+1} = [p](V^n) + dp,
        #: dp = dt [p]'(V^n) int v . n, a seventh border row and column (docs/formulation.md)
        self.implicit_pressure = bool(self.reduced_volume) and implicit and implicit_pressure
        self.nborder = 7 if self.implicit_pressure else 6
        self._dp_dv = 0.0
        self.pressure_increment = 0.0
        self.kappa_b = float(kappa_b)
        self.mu = float(mu)
        if linear not in LINEAR_SOLVERS:
            raise ValueError(f"linear must be one of {', '.join(LINEAR_SOLVERS)}, not {linear!r}")
        self.linear = linear
        #: whether a factorisation (or preconditioner) is kept across solves
        self.lagged = linear != "lu"
        self._base_iterations = 0  # the first solve's iterations after a preconditioner build
        self.refactor_iterations = int(refactor_iterations)
        self._factor_due = True
        self._factor_seconds = self._krylov_seconds = 0.0
        #: Counts: factorisations, Krylov iterations, solves.
        self.stats: dict[str, int] = defaultdict(int)
        #: Work skipped because the geometry did not change (curvature updates).
        self.reused: dict[str, int] = defaultdict(int)
        order = geometry_order(mesh)
        if order != 2:
            raise ValueError(
                "dynamics need P2 geometry (mesh.order = 2) so that the Lagrangian mesh moves with "
                "the P2 velocity exactly; mesh.order = 1 is for geometry studies only"
            )
        self.V = fem.functionspace(mesh, ("Lagrange", 2, (3,)))
        self.Q = fem.functionspace(mesh, ("Lagrange", 1))
        self.K = fem.functionspace(mesh, ("Lagrange", curvature_degree, (3,)))
        self.node_of_dof = node_of_dof(self.V)

        self.v = fem.Function(self.V, name="velocity")
        self.lam = fem.Function(self.Q, name="tension")
        self.kappa_new = fem.Function(self.K, name="curvature_new")
        self.kappa = fem.Function(self.K, name="curvature")  # kappa^n, exact for X^n
        self.dt_c = fem.Constant(mesh, PETSc.ScalarType(dt))
        self.p0 = fpr.pressure_jump(gamma)
        self.p = fem.Constant(mesh, PETSc.ScalarType(self.p0))  # [p](V^n) with solute
        self.load = fem.Function(self.V, name="load")  # nodal virtual-work vector (contact hook)
        self.has_load = False
        #: the history velocity of :meth:`solve` (the BDF2 scheme's), and its form (compiled
        #: on first use)
        self.v_hist = fem.Function(self.V, name="history_velocity")
        self._hist_form = self._hist_div_form = None

        dx = fg.measure(mesh, quadrature_degree)
        self.dx = dx
        n = fg.normal(mesh)
        v, w = ufl.TrialFunction(self.V), ufl.TestFunction(self.V)
        lam, q = ufl.TrialFunction(self.Q), ufl.TestFunction(self.Q)
        k, eta = ufl.TrialFunction(self.K), ufl.TestFunction(self.K)
        theta = 1.0 if implicit else 0.0
        a_vk, a_kv, a_kk, L_v, L_k = fb.implicit_blocks(
            mesh, v, w, k, eta, self.kappa, self.kappa_b, self.dt_c, theta, dx)

        a_vv = fd.dissipation(v, w, n, self.mu, dx)
        if math.isfinite(self.permeability):
            a_vv = a_vv + fpm.permeation(v, w, n, self.permeability, dx)

        def bilinear(lam, q):
            return [[a_vv, -fi.incompressibility(lam, w, dx), a_vk],
                    [-fi.incompressibility(q, v, dx), None, None],
                    [a_kv, None, a_kk]]

        a = bilinear(lam, q)
        self._choose_assembly(assembly, bilinear)
        #: uniform divergence source s of the area-drift feedback (0: the exact constraint)
        self.area_source = fem.Constant(mesh, PETSc.ScalarType(0.0))
        L0 = -fpr.pressure_force(mesh, self.p, w, dx)
        L = [L0 if L_v is None else L_v + L0, -fi.area_source(q, self.area_source, dx), L_k]
        # A shape derivative must be the outermost operator of its form: assembled on its own.
        self.fb_form = fem.form(fb.bending_force(mesh, self.kappa, self.kappa_b, w, dx))
        self.a = fem.form(a)
        self.L = fem.form(L)
        # Explicit curvature kappa^n: M kappa = -K X.
        self.m_form = fem.form(fb.curvature_lhs(k, eta, dx))
        self.c_form = fem.form(fb.curvature_rhs(mesh, eta, dx))
        # Rigid modes (mass-weighted: int r_k . w) and diagnostics.
        self.z_forms = [fem.form(ufl.inner(r, w) * dx) for r in fg.rigid_modes(mesh)]
        self._zvol_form = fem.form(fpr.pressure_force(mesh, 1.0, w, dx))  # z = int w . n
        self._diagnostic_forms(n, dx)

        #: Accumulated wall time per phase (seconds): curvature, assemble, factor, solve.
        self.timings: dict[str, float] = defaultdict(float)
        self._setup_linear_algebra()

    def _choose_assembly(self, assembly: str, bilinear) -> None:
        """``native``: the blocks into dolfinx CSR (the tension blocks with the scalar P1 space
        as component 0 of vector P1, same dofmap: dolfinx's CSR assembly needs equal row and
        column block sizes); ``petsc``: dolfinx's blocked PETSc assembly."""
        if assembly not in ("native", "petsc"):
            raise ValueError(f"assembly must be 'native' or 'petsc', not {assembly!r}")
        self.assembly = assembly
        if assembly != "native":
            return
        Q3 = fem.functionspace(self.mesh, ("Lagrange", 1, (3,)))
        same = (np.array_equal(Q3.dofmap.list, self.Q.dofmap.list)
                and Q3.dofmap.index_map.size_local == self.Q.dofmap.index_map.size_local
                and np.array_equal(Q3.dofmap.index_map.ghosts, self.Q.dofmap.index_map.ghosts))
        if not self.comm.allreduce(same, op=MPI.LAND):
            self.assembly = "petsc"  # not expected; the PETSc path is always right
            return
        a_native = bilinear(ufl.TrialFunction(Q3)[0], ufl.TestFunction(Q3)[0])
        self._a_native = {(i, j): f for i, row in enumerate(a_native)
                          for j, f in enumerate(row) if f is not None}

    def _diagnostic_forms(self, n, dx) -> None:
        """The forms of a row: D, the energies' rates and values, area, tension, volume."""
        mesh = self.mesh
        vv = self.v
        self.D_form = fem.form(fd.dissipation(vv, vv, n, self.mu, dx))
        self.Dh_form = None
        if math.isfinite(self.permeability):
            self.Dh_form = fem.form(fpm.permeation(vv, vv, n, self.permeability, dx))
        self.dEb_form = fem.form(fb.bending_force(mesh, self.kappa, self.kappa_b, vv, dx))
        self.dEp_form = fem.form(fpr.pressure_force(mesh, self.p, vv, dx))
        self.Eb_form = fem.form(fb.bending_energy(self.kappa, self.kappa_b, dx))
        self.area_form = fem.form(fg.area(dx))
        self.tension_form = fem.form(self.lam * dx)
        #: int lambda div_G v: the tension's work on the computed velocity (s int lambda when
        #: div_G v = s holds; also right for a combination of solves, e.g. Richardson)
        self.tension_work_form = fem.form(fi.incompressibility(self.lam, self.v, dx))
        self.vol_form = fem.form(fg.volume(mesh, dx))
        self.div_form = fem.form(ufl.div(vv) ** 2 * dx)

    # -- set-up ---------------------------------------------------------------------------
    def _setup_linear_algebra(self) -> None:
        comm = self.comm
        self.M = fpetsc.create_matrix(self.m_form)
        self.ck = fpetsc.create_vector(self.K)
        self.ksp_curv = _ksp(comm, self.M, CURVATURE_PREFIX, MASS_DEFAULTS)

        self.A = fpetsc.create_matrix(self.a, kind="mpi")
        self.b = fpetsc.create_vector(fem.extract_function_spaces(self.L), kind="mpi")
        rs, re = self.A.getOwnershipRange()
        self._row_start = rs
        self.N = self.A.getSize()[0]
        nloc = re - rs
        self._blocks: BlockAssembler | None = None
        if self.assembly == "native":
            # global rows of the monolithic matrix of every local dof of each space
            spaces = [self.V, self.Q, self.K]
            index_sets = _cpp.la.petsc.create_index_sets(
                [(W.dofmap.index_map, W.dofmap.index_map_bs) for W in spaces])
            lg_rows, lg_cols = self.A.getLGMap()
            numbering = [lg_rows.apply(iset.getIndices()).astype(np.int64)
                         for iset in index_sets]
            same = all(np.array_equal(lg_cols.apply(iset.getIndices()), g)
                       for iset, g in zip(index_sets, numbering, strict=True))
            assert same, "the blocked matrix has different row and column numberings"
            self._blocks = BlockAssembler(self._a_native, spaces, [False, True, False],
                                          numbering, self.mesh)
            rows = self._blocks.rows.astype(PETSc.IntType)
            cols = self._blocks.cols.astype(PETSc.IntType)
            self.A.destroy()  # only its layout was needed
            self.A = None
        else:
            self.A.zeroEntries()
            fpetsc.assemble_matrix(self.A, self.a)
            self.A.assemble()
            ai, aj, _ = self.A.getValuesCSR()
            rows = np.repeat(np.arange(rs, re, dtype=PETSc.IntType), np.diff(ai))
            cols = aj.astype(PETSc.IntType)
        # Which rows of the block vector are velocity rows.
        ones = [fem.Function(self.V), fem.Function(self.Q), fem.Function(self.K)]
        ones[0].x.array[:] = 1.0
        mask = self.b.duplicate()
        fpetsc.assign(ones, mask)
        self.vel_rows = np.flatnonzero(mask.getArray(readonly=True) != 0.0).astype(np.int32)
        mask.destroy()
        # Gather the global indices of all velocity rows on the last rank (it owns the 6 rows).
        last = comm.size - 1
        vel_global = (self.vel_rows + rs).astype(PETSc.IntType)
        counts = comm.gather(len(vel_global), root=last)
        all_vel = comm.gather(vel_global, root=last)
        self._vel_counts = counts
        # Border columns: each velocity row gets the multiplier columns N..N+nb-1 (the six
        # rigid modes, and the pressure increment with the implicit solute law).
        nb = self.nborder
        brow = np.repeat(vel_global, nb)
        bcol = np.tile(np.arange(self.N, self.N + nb, dtype=PETSc.IntType), len(vel_global))
        coo_r = [rows, brow]
        coo_c = [cols, bcol]
        extra = nb if comm.rank == last else 0
        if comm.rank == last:
            allv = np.concatenate(all_vel)
            coo_r.append(np.repeat(np.arange(self.N, self.N + nb, dtype=PETSc.IntType),
                                   len(allv)))
            coo_c.append(np.tile(allv, nb))
            # A zero diagonal entry for each multiplier keeps MUMPS' pattern symmetric.
            coo_r.append(np.arange(self.N, self.N + nb, dtype=PETSc.IntType))
            coo_c.append(np.arange(self.N, self.N + nb, dtype=PETSc.IntType))
        self._nnz_A = len(rows)
        self.Aaug = PETSc.Mat().create(comm)
        self.Aaug.setSizes(((nloc + extra, self.N + nb), (nloc + extra, self.N + nb)))
        self.Aaug.setType(PETSc.Mat.Type.AIJ)
        self.Aaug.setPreallocationCOO(np.concatenate(coo_r), np.concatenate(coo_c))
        self._coo_values = np.zeros(sum(len(r) for r in coo_r), dtype=PETSc.ScalarType)
        self.xaug, self.baug = self.Aaug.createVecs()
        self._block = None
        if self.linear == "iterative":
            self._block = BlockPreconditioner(self, STOKES_PREFIX)
            self.ksp = PETSc.KSP().create(comm)  # made with its preconditioner by _factor
        else:
            self.ksp = _ksp(comm, self.Aaug, STOKES_PREFIX,
                            LAGGED_DEFAULTS if self.lagged else LU_DEFAULTS)
        if self.lagged:
            self.ksp.setInitialGuessNonzero(True)  # the previous step's solution
        self.x = self.b.duplicate()
        self.zfun = fem.Function(self.V)
        self.zblk = self.b.duplicate()
        self._zero_blocks = [fem.Function(self.Q), fem.Function(self.K)]
        self.mu_rigid = np.zeros(6)
        self._op = self.Aaug  # the operator of the last solve (Aaug, or Aaug + dt H)
        self._pmat = self.Aaug  # the matrix whose factorisation the KSP holds
        self._H: PETSc.Mat | None = None
        self._curv_x: np.ndarray | None = None  # geometry and kappa of the last curvature
        self._curv_kappa: np.ndarray | None = None
        self._geometry_vectors: tuple | None = None
        self._bending = self.b.duplicate()  # the bending force of X^n (a block vector)

    def node_rows(self) -> np.ndarray:
        """Global rows of the bordered system for the velocity at every local geometry node
        (owned and ghost), shape (n_nodes, 3): where a nodal stiffness enters the matrix."""
        rs = self._row_start
        own = self.V.dofmap.index_map.size_local
        f = fem.Function(self.V)
        f.x.array[: 3 * own] = rs + self.vel_rows[: 3 * own]
        f.x.scatter_forward()
        rows = np.full((len(self.mesh.geometry.x), 3), -1, dtype=np.int64)
        rows[self.node_of_dof] = np.rint(f.x.array.reshape(-1, 3)).astype(np.int64)
        return rows

    # -- per-step work --------------------------------------------------------------------
    def _same_geometry(self) -> bool:
        """Whether the geometry and kappa are those of the last curvature update (collective)."""
        same = (self._curv_x is not None
                and np.array_equal(self._curv_x, self.mesh.geometry.x)
                and np.array_equal(self._curv_kappa, self.kappa.x.array))
        return bool(self.comm.allreduce(same, op=MPI.LAND))

    def update_curvature(self) -> None:
        """kappa^n from the current geometry (exact discrete Laplace-Beltrami of X).

        Skipped when the geometry (and kappa) are those of the last update, e.g. for the second
        solve at X^n of the extrapolated scheme; the rigid-mode columns and the bending force
        of the geometry are then kept too.
        """
        if self._same_geometry():
            self.reused["curvature"] += 1
            return
        self._geometry_vectors = None
        self.M.zeroEntries()
        fpetsc.assemble_matrix(self.M, self.m_form)
        self.M.assemble()
        with self.ck.localForm() as loc:
            loc.set(0.0)
        fpetsc.assemble_vector(self.ck, self.c_form)
        _ghost_scatter(self.ck)
        self.ksp_curv.solve(self.ck, self.kappa.x.petsc_vec)
        _check(self.ksp_curv, "curvature (mass)")
        self.kappa.x.scatter_forward()
        self._curv_x = self.mesh.geometry.x.copy()
        self._curv_kappa = self.kappa.x.array.copy()

    def _rigid_columns(self) -> list[np.ndarray]:
        """The border columns int r_k . w of the fixed modes (zero for a free one), and with
        the implicit solute law the volume column z = int w . n."""
        cols = [self._velocity_block(zf).getArray(readonly=True)[self.vel_rows].copy()
                if fixed else np.zeros(len(self.vel_rows))
                for zf, fixed in zip(self.z_forms, self.fixed_modes, strict=True)]
        if self.implicit_pressure:
            cols.append(self._velocity_block(self._zvol_form).getArray(readonly=True)
                        [self.vel_rows].copy())
        return cols

    def _volume_with_reference(self) -> float:
        """The enclosed volume; with solute and no V_0 given yet, it becomes V_0."""
        vol = self.scalar(self.vol_form)
        if self.reduced_volume and self.volume0 is None:
            self.volume0 = vol
        return vol

    def update_pressure(self) -> None:
        """[p] = [p](V) of the current shape (:mod:`forms.osmotic`; constant without solute)."""
        if not self.reduced_volume:
            return
        vol = self._volume_with_reference()
        if not vol > 0.0:
            raise SolveError(f"the enclosed volume is {vol:.6g}: the shape has turned inside out")
        self.p.value = fos.osmotic_pressure(self.p0, self.reduced_volume, self.volume0, vol)
        self._dp_dv = fos.osmotic_stiffness(self.p0, self.reduced_volume, self.volume0, vol)

    def _velocity_block(self, form) -> PETSc.Vec:
        """Assemble a linear form on V and return it as a block vector (zero lambda, kappa)."""
        self.zfun.x.array[:] = 0.0
        fem.assemble_vector(self.zfun.x.array, form)
        self.zfun.x.scatter_reverse(_la_add())
        fpetsc.assign([self.zfun, *self._zero_blocks], self.zblk)
        return self.zblk

    def solve(self, load: np.ndarray | None = None,
              stiffness: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
              history: np.ndarray | None = None) -> None:
        """Solve for v^n, lambda^n, kappa^{n+1} on the current geometry.

        Args:
            load: Optional nodal virtual-work vector in the velocity space (dof-block layout,
                shape (ndofs_local_with_ghosts, 3)): the contact hook. Its entries are the forces
                on the geometry nodes, F(w) = sum_i F_i . w_i.
            stiffness: Optional stiffness H of the load as COO entries (rows, cols, values) in
                the rows of :meth:`node_rows` (duplicates and other ranks' entries add): the
                load is then taken at X^n + dt v, F - dt H v (linearly implicit), i.e. dt H is
                added to the velocity block.
            history: Optional velocity v_hist (the array of a function of V): the new position
                is then X + dt (v - v_hist), in the curvature row (:func:`forms.bending.
                history_rhs`) and in the implicit load, F - dt H (v - v_hist).
        """
        # petsc4py defers the destruction of parallel objects that Python has dropped (the
        # matrices of the last solve: H, A + dt H, their sum) to a collective clean-up; without
        # it each solve on 2 ranks kept its matrices (the 3230-vertex collapse: 12.3 GiB on one
        # rank at step 433; docs/robustness.md, "Memory on several ranks")
        PETSc.garbage_cleanup(self.comm)
        tick = time.perf_counter()
        self.update_curvature()
        self.update_pressure()
        tock = time.perf_counter()
        self.timings["curvature"] += tock - tick
        tick = tock
        if self._geometry_vectors is None:  # rigid columns and bending force of X^n
            self._velocity_block(self.fb_form).copy(self._bending)
            self._geometry_vectors = (self._rigid_columns(), self._bending)
        cols, bending = self._geometry_vectors
        # one preallocated value buffer in COO order (no concatenation copies of the nnz)
        vals = self._coo_values
        na = self._nnz_A
        if self._blocks is not None:
            self._blocks.assemble(vals, parallel=self.comm.size > 1)
        else:
            self.A.zeroEntries()
            fpetsc.assemble_matrix(self.A, self.a)
            self.A.assemble()
            vals[:na] = self.A.getValuesCSR()[2]
        with self.b.localForm() as loc:
            loc.set(0.0)
        fpetsc.assemble_vector(self.b, self.L)
        _ghost_scatter(self.b)
        self.b.axpy(-1.0, bending)
        if history is not None:
            self._add_history(history)
        if load is not None:
            self.load.x.array[:] = np.asarray(load).ravel()
            fpetsc.assign([self.load, *self._zero_blocks], self.zblk)
            self.b.axpy(1.0, self.zblk)
            self.has_load = True
        else:
            self.has_load = False
        # The border (rigid-mode columns and rows) of the bordered matrix, in COO order.
        border = np.stack(cols, axis=1).ravel()  # row-major: (velocity row, mode)
        last = self.comm.size - 1
        gathered = [self.comm.gather(c, root=last) for c in cols]
        nb = len(border)
        vals[na:na + nb] = border
        nbord = self.nborder
        if self.comm.rank == last:
            vals[na + nb:len(vals) - nbord] = np.concatenate([np.concatenate(g)
                                                              for g in gathered])
            # a free mode's multiplier is decoupled: 1 mu_k = 0
            vals[len(vals) - nbord:len(vals) - nbord + 6] = np.where(self.fixed_modes, 0.0, 1.0)
            if self.implicit_pressure:  # z^T v - dp / (dt [p]'(V)) = z^T v_hist
                vals[-1] = -1.0 / (float(self.dt_c.value) * self._dp_dv)
        self.Aaug.setValuesCOO(vals)
        self.Aaug.assemble()
        nloc = self.b.getLocalSize()
        barr = self.baug.getArray()
        barr[:nloc] = self.b.getArray(readonly=True)
        barr[nloc:] = 0.0
        if self.implicit_pressure and history is not None:
            own = 3 * self.V.dofmap.index_map.size_local
            zh = self.comm.allreduce(float(np.dot(cols[6][:own], history[:own])), op=MPI.SUM)
            if self.comm.rank == last:
                barr[nloc + 6] = zh
        op = self.Aaug
        self._H = None
        if stiffness is not None and self.comm.allreduce(len(stiffness[0]), op=MPI.SUM):
            self._H = self._coo_matrix(*stiffness)
            op = _SumOperator.make(self.Aaug, self._H, float(self.dt_c.value))
            if not self.lagged or self._factor_due:
                op = _SumOperator.assembled(op)  # factorised now
        if self._H is not None and history is not None:  # + dt H v_hist to the load
            self._add_stiffness_history()
        tock = time.perf_counter()
        self.timings["assemble"] += tock - tick
        self._factor_and_solve(op)
        xa = self.xaug.getArray(readonly=True)
        finite = bool(np.all(np.isfinite(xa)))
        if not self.comm.allreduce(finite, op=MPI.LAND):
            raise SolveError("non-finite values in the velocity/tension/curvature solution")
        self.x.getArray()[:] = xa[:nloc]
        lapetsc._ghost_update(self.x, PETSc.InsertMode.INSERT, PETSc.ScatterMode.FORWARD)
        fpetsc.assign(self.x, [self.v, self.lam, self.kappa_new])
        mu = xa[nloc:] if self.comm.rank == last else np.zeros(self.nborder)
        mu = self.comm.bcast(np.array(mu), root=last)
        self.mu_rigid = mu[:6]
        #: the pressure increment [p]^{n+1} - [p](V^n) of the implicit solute law (else 0)
        self.pressure_increment = float(mu[6]) if self.implicit_pressure else 0.0
        if self._H is not None and self.has_load:  # applied load F - dt H v (for the budget)
            hv = self._H.createVecLeft()
            self._H.mult(self.xaug, hv)
            own = self.V.dofmap.index_map.size_local
            hrows = hv.getArray(readonly=True)[self.vel_rows[: 3 * own]]
            self.load.x.array[: 3 * own] -= float(self.dt_c.value) * hrows
            hv.destroy()

    def history_divergence(self):
        """The form int div_G v_hist (compiled on first use)."""
        if self._hist_div_form is None:
            self._hist_div_form = fem.form(ufl.div(self.v_hist) * self.dx)
        return self._hist_div_form

    def _add_history(self, history: np.ndarray) -> None:
        """The curvature row's history term into ``b`` (its form and work vectors made on
        first use, then reused every solve)."""
        if self._hist_form is None:
            k = ufl.TestFunction(self.K)
            self._hist_form = fem.form(fb.history_rhs(self.v_hist, k, self.kappa_b, self.dx))
            self._hist_blocks = [fem.Function(self.V), fem.Function(self.Q),
                                 fem.Function(self.K)]
            self._hist_vec = self.b.duplicate()
        self.v_hist.x.array[:] = history
        kf = self._hist_blocks[2]
        kf.x.array[:] = 0.0
        fem.assemble_vector(kf.x.array, self._hist_form)
        kf.x.scatter_reverse(_la_add())
        fpetsc.assign(self._hist_blocks, self._hist_vec)
        self.b.axpy(1.0, self._hist_vec)

    def _add_stiffness_history(self) -> None:
        """dt H v_hist into the load (the right-hand side and the applied load of the row)."""
        fpetsc.assign([self.v_hist, *self._zero_blocks], self.zblk)
        nloc = self.zblk.getLocalSize()
        xin = self._H.createVecRight()
        xin.getArray()[:nloc] = self.zblk.getArray(readonly=True)
        hv = self._H.createVecLeft()
        self._H.mult(xin, hv)
        dt = float(self.dt_c.value)
        self.baug.axpy(dt, hv)
        own = self.V.dofmap.index_map.size_local
        self.load.x.array[: 3 * own] += dt * hv.getArray(readonly=True)[self.vel_rows[: 3 * own]]
        xin.destroy()
        hv.destroy()

    def _coo_matrix(self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> PETSc.Mat:
        """A matrix of the bordered system's layout from COO entries (any rank's rows)."""
        H = PETSc.Mat().create(self.comm)
        H.setSizes(self.Aaug.getSizes())
        H.setType(PETSc.Mat.Type.AIJ)
        H.setPreallocationCOO(rows.astype(PETSc.IntType), cols.astype(PETSc.IntType))
        H.setValuesCOO(vals.astype(PETSc.ScalarType))
        H.assemble()
        return H

    def _drop_sum(self) -> None:
        """Destroy the operator of the last solve if it is an unassembled sum the KSP has just
        let go of: a Python matrix that was an operator is not freed by dropping it, nor by
        ``PETSc.garbage_cleanup`` (on 2 ranks, 4 MiB per lagged solve at 412 vertices)."""
        if self._op is not None and self._op.getType() == PETSc.Mat.Type.PYTHON:
            self._op.destroy()

    def _factor(self, op: PETSc.Mat) -> None:
        """LU of ``op`` (the symbolic analysis is reused while the pattern is that of Aaug),
        or the block preconditioner built from it (``linear = "iterative"``)."""
        tick = time.perf_counter()
        if self._block is not None:
            self.ksp.destroy()
            self.ksp = self._block.make_ksp(op, float(self.dt_c.value))
            self._op = self._pmat = op
            self._base_iterations = 0
        else:
            if op is not self._pmat or op is not self._op:
                self.ksp.setOperators(op, op)
                self._drop_sum()
            self._op = self._pmat = op
            pc = self.ksp.getPC()
            pc.setReusePreconditioner(False)
            pc.setUp()
        self.ksp.getPC().setReusePreconditioner(self.lagged)
        self._factor_seconds = time.perf_counter() - tick
        self.timings["factor"] += self._factor_seconds
        self.stats["factorisations"] += 1
        self._factor_due = False
        self._krylov_seconds = 0.0

    def _factor_and_solve(self, op: PETSc.Mat) -> None:
        """Direct LU solve, or the lagged-LU GMRES solve with refactorisation on demand.

        ``op`` is Aaug or Aaug + dt H; a lagged solve keeps the held factorisation (of an
        earlier step's operator, whatever its pattern) as the preconditioner of ``op``. Aaug +
        dt H is assembled only to be factorised: the Krylov iterations of a lagged solve apply
        it as a sum (:class:`_SumOperator`), which saves copying the matrix into the pattern
        of the sum (0.1-0.2 s per solve at 3230 vertices).
        """
        if not self.lagged or self._factor_due:
            self._factor(_SumOperator.assembled(op))
        else:
            if op is not self._op:
                self.ksp.setOperators(op, self._pmat)
                self._drop_sum()
                self._op = op
            self.ksp.getPC().setReusePreconditioner(True)
            if op.getType() == PETSc.Mat.Type.PYTHON:
                self.stats["unassembled_sum_solves"] += 1
        tick = time.perf_counter()
        self.ksp.solve(self.baug, self.xaug)
        if self.lagged and self.ksp.getConvergedReason() <= 0:
            # the old factorisation no longer preconditions well: refactor
            self._factor(_SumOperator.assembled(op))
            tick = time.perf_counter()
            self.ksp.solve(self.baug, self.xaug)
        seconds = time.perf_counter() - tick
        self.timings["solve"] += seconds
        _check(self.ksp, "Stokes (saddle point)")
        its = self.ksp.getIterationNumber()
        self.stats["iterations"] += its
        self.stats["solves"] += 1
        self._krylov_seconds += seconds
        # refactor once the iterations grow and the Krylov time spent on the held factorisation
        # exceeds half of what it cost (an expensive factorisation, e.g. of A + dt H with
        # contact, is kept longer than a cheap one)
        if self._block is not None and not self._base_iterations:
            self._base_iterations = its
        limit = (1.5 * self._base_iterations if self._block is not None
                 else self.refactor_iterations)
        if self.lagged and its > limit and self._krylov_seconds > 0.5 * self._factor_seconds:
            self._factor_due = True

    # -- diagnostics ----------------------------------------------------------------------
    def scalar(self, form) -> float:
        return self.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)

    def dissipation(self) -> float:
        """D of the computed v: viscous, plus hydraulic with finite permeability."""
        D = self.scalar(self.D_form)
        return D + self.scalar(self.Dh_form) if self.Dh_form is not None else D

    def rates(self) -> StepRates:
        """D, dE_b/dt, dE_p/dt and dE_c/dt at X^n along the computed v^n."""
        dEc = 0.0
        if self.has_load:
            own = self.V.dofmap.index_map.size_local
            local = float(np.dot(self.load.x.array[: 3 * own], self.v.x.array[: 3 * own]))
            dEc = -self.comm.allreduce(local, op=MPI.SUM)
        # exactly 0 while the feedback is off (div_G v = 0 then holds to round-off only)
        s = float(self.area_source.value)
        area_power = self.scalar(self.tension_work_form) if s else 0.0
        D_h = self.scalar(self.Dh_form) if self.Dh_form is not None else 0.0
        return StepRates(D=self.scalar(self.D_form) + D_h, dEb=self.scalar(self.dEb_form),
                         dEp=self.scalar(self.dEp_form), dEc=dEc, area_power=area_power,
                         D_h=D_h)

    def energies(self) -> dict[str, float]:
        area = self.scalar(self.area_form)
        vol = self._volume_with_reference()
        return {"area": area, "volume": vol, "E_b": self.scalar(self.Eb_form),
                "E_p": fos.osmotic_energy(self.p0, self.reduced_volume, self.volume0, vol)}

    def move(self, dt: float) -> None:
        """Lagrangian update of every geometry node: X^{n+1} = X^n + dt v^n."""
        vals = self.v.x.array.reshape(-1, 3)
        self.mesh.geometry.x[self.node_of_dof] += dt * vals

    def set_dt(self, dt: float) -> None:
        self.dt_c.value = dt


class _SumOperator:
    """The operator A + c H as a PETSc Python matrix (y = A x + c H x), not assembled."""

    def __init__(self, A: PETSc.Mat, H: PETSc.Mat, c: float) -> None:
        self.A, self.H, self.c = A, H, c
        self._tmp = H.createVecLeft()

    @classmethod
    def make(cls, A: PETSc.Mat, H: PETSc.Mat, c: float) -> PETSc.Mat:
        """A + c H as a Python matrix (not named ``create``: petsc4py calls that on a context)."""
        op = PETSc.Mat().createPython(A.getSizes(), context=cls(A, H, c), comm=A.getComm())
        op.setUp()
        return op

    @staticmethod
    def assembled(op: PETSc.Mat) -> PETSc.Mat:
        """``op`` itself if it is assembled, else A + c H assembled (to be factorised)."""
        if op.getType() != PETSc.Mat.Type.PYTHON:
            return op
        ctx = op.getPythonContext()
        out = ctx.A.duplicate(copy=True)
        out.axpy(ctx.c, ctx.H, PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        return out

    def mult(self, mat: PETSc.Mat, x: PETSc.Vec, y: PETSc.Vec) -> None:
        self.A.mult(x, y)
        self.H.mult(x, self._tmp)
        y.axpy(self.c, self._tmp)


def _la_add():
    import dolfinx.la

    return dolfinx.la.InsertMode.add
