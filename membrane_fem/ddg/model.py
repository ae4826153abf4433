"""The Onsager solve and the forward-Euler step of the DDG baseline.

Each step solves the saddle point

      [ K   -C^T ] [v     ]   [-grad E]
      [-C    0   ] [lambda] = [   0   ]

(K the dissipation, C = B or the vertex-averaged B the area constraint, of
:mod:`membrane_fem.ddg.operators`), which is the stationarity of the Rayleighian
1/2 v^T K v + grad E . v - lambda^T C v; it implies D + dE/dt = v^T K v + grad E . v = 0 to
round-off. The six rigid motions (translations e_k, rotations e_k x (X - mean X)) span its null
space; they are removed by projection (load and v made orthogonal to them), which is equivalent
to six Lagrange multipliers but keeps the matrix sparse (see :meth:`DDGMembrane.velocity`). Then
X <- X + dt v (forward Euler; bending explicit, so dt is limited by the stiffest mesh-scale mode,
dt_max ~ 0.17 h^4; see ``docs/ddg.md``).

Known limitation: the default per-face (P0) tension partially locks (l = 4 relaxes ~37% too
slowly on 412-800 vertices); ``tension="vertex"`` does not (docs/ddg.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from membrane_fem.ddg.operators import DDGSurface


@dataclass
class Flow:
    """One Onsager solve on the current shape.

    Attributes:
        v: Vertex velocities (n, 3).
        tension: Tension multipliers lambda (per face, or per vertex with ``tension="vertex"``).
        rigid: Components of the load d(E_b + E_p)/dX along the six orthonormal rigid modes (net
            force and torque; zero up to round-off for the invariant energies), removed.
        D: Dissipation v^T K v = 2 mu sum_f A_f E_f:E_f.
        dE_b: Bending power grad E_b . v.
        dE_p: Pressure power [p] grad V . v.
        max_div: max_f |div_f v| (zero to round-off for the face constraint).
        iterations: Iterative-refinement sweeps of the solve.
        seconds: Wall time of assembly and solve.
    """

    v: np.ndarray
    tension: np.ndarray
    rigid: np.ndarray
    D: float
    dE_b: float
    dE_p: float
    max_div: float
    iterations: int
    seconds: float

    @property
    def residual(self) -> float:
        """Power-budget residual D + dE_b + dE_p (zero to round-off)."""
        return self.D + self.dE_b + self.dE_p


class DDGMembrane(DDGSurface):
    """A closed P1 membrane with DDG bending, face-wise Stokes dissipation and area constraint:
    the :class:`~membrane_fem.ddg.operators.DDGSurface` that moves by the Onsager solve.

    Args: those of :class:`~membrane_fem.ddg.operators.DDGSurface`, and
        lagged: Reuse the LU factorisation of an earlier shape for iterative refinement while it
            converges within ``refactor_after`` sweeps (the result is the exact solve to
            ``rtol`` either way; default True).
    """

    def __init__(self, x: np.ndarray, cells: np.ndarray, *, gamma: float = 0.0,
                 kappa_b: float = 1.0, mu: float = 1.0, tension: str = "face",
                 dilatation: float = 0.0, lagged: bool = True) -> None:
        super().__init__(x, cells, gamma=gamma, kappa_b=kappa_b, mu=mu, tension=tension,
                         dilatation=dilatation)
        self.lagged = bool(lagged)
        self._lu = None
        self.factorisations = 0

    # ------------------------------------------------------------------ dynamics
    def _saddle_pattern(self) -> None:
        """Sparsity pattern of the regularised saddle matrix, built once (the mesh topology is
        fixed): COO entries -> CSC slots, so each step only sums new values into place."""
        N, F = 3 * self.nverts, self.nfaces
        dof = (3 * self.cells[:, :, None] + np.arange(3)[None, None, :]).reshape(-1, 9)
        kr, kc = self._kidx
        if self.tension == "face":
            cr = np.repeat(np.arange(F), 9)
            cc = dof.reshape(-1)
            m = F
        else:  # row = vertex of the face, columns = the face's 9 velocity dofs
            cr = np.repeat(self.cells.reshape(-1), 9)
            cc = np.repeat(dof, 3, axis=0).reshape(-1)
            m = self.nverts
        rows = np.concatenate([kr, N + cr, cc, np.arange(N + m)])
        cols = np.concatenate([kc, cc, N + cr, np.arange(N + m)])
        size = N + m
        key = cols.astype(np.int64) * size + rows
        uniq, inv = np.unique(key, return_inverse=True)
        indptr = np.searchsorted(uniq // size, np.arange(size + 1)).astype(np.int64)
        self._pattern = dict(size=size, m=m, inv=inv, nslots=len(uniq),
                             indices=(uniq % size).astype(np.int32), indptr=indptr)

    def _constraint_values(self, A: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Values of C in the order of :meth:`_saddle_pattern`."""
        vals = (A[:, None, None] * g).reshape(-1, 9)  # (F, 9): A_f g_a,j
        if self.tension == "face":
            return vals.reshape(-1)
        return np.repeat(vals / 3.0, 3, axis=0).reshape(-1)

    def saddle_matrix(self) -> tuple[sp.csc_matrix, np.ndarray, int]:
        """The regularised, symmetric quasi-definite saddle matrix
        Mr = [[K + d1 I, -C^T], [-C, -d2 I]] (CSC) and its diagonal shift d, so that the exact
        Onsager matrix is M = [[K, -C^T], [-C, 0]] = Mr - diag(d). Returns (Mr, d, rows of C).
        """
        if getattr(self, "_pattern", None) is None:
            self._saddle_pattern()
        pat = self._pattern
        A, n, g = self.face_geometry()
        kloc = self._dissipation_local(A, n, g)
        cv = self._constraint_values(A, g)
        N, m = 3 * self.nverts, pat["m"]
        # scales: mean diagonal of K and mean squared row norm of C
        kdiag = np.bincount(self._kidx[0][self._kidx[0] == self._kidx[1]],
                            kloc.reshape(-1)[self._kidx[0] == self._kidx[1]], minlength=N)
        kd = float(kdiag.mean())
        cd = float((cv**2).sum() / m)
        d = np.concatenate([np.full(N, self.regularisation * kd),
                            np.full(m, -self.regularisation * cd / kd)])
        vals = np.concatenate([kloc.reshape(-1), -cv, -cv, d])
        data = np.bincount(pat["inv"], vals, minlength=pat["nslots"])
        Mr = sp.csc_matrix((data, pat["indices"], pat["indptr"]), shape=(pat["size"],) * 2)
        return Mr, d, m

    #: Relative size of the quasi-definite regularisation of the factorised matrix.
    regularisation: float = 1e-8
    #: Relative residual at which the solve stops.
    rtol: float = 1e-11
    #: Most refinement sweeps per factorisation.
    max_sweeps: int = 40
    #: Refinement sweeps with a lagged factorisation after which it is renewed next time.
    refactor_after: int = 12
    #: A sweep reducing the residual by less than this factor counts as stalled (refactorise).
    stall: float = 0.7

    def _factorise(self, Mr: sp.csc_matrix) -> None:
        self._lu = spla.splu(Mr, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                             options=dict(SymmetricMode=True))
        self.factorisations += 1

    def _solve(self, Mr: sp.csc_matrix, d: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
        """Solve M x = b, M = Mr - diag(d) (singular, consistent: rigid null space), by iterative
        refinement on a (possibly lagged) LU of the regularised Mr; a stalling refinement
        (contraction worse than ``stall`` per sweep) renews the factorisation and continues."""
        bn = float(np.linalg.norm(b)) or 1.0
        x = np.zeros_like(b)
        r = b
        rn = bn
        sweeps = 0
        for attempt in range(2):
            if self._lu is None or attempt == 1 or not self.lagged:
                self._factorise(Mr)
            for _ in range(self.max_sweeps):
                x = x + self._lu.solve(r)
                r = b - (Mr @ x - d * x)
                prev, rn = rn, float(np.linalg.norm(r))
                sweeps += 1
                if rn <= self.rtol * bn:
                    if attempt == 0 and sweeps > self.refactor_after:
                        self._lu = None  # renew at the next solve
                    return x, sweeps
                if rn > self.stall * prev:
                    break
        if rn <= 1e3 * self.rtol * bn:  # round-off floor of an ill-conditioned (distorted) mesh
            return x, sweeps
        raise RuntimeError(f"DDG saddle-point solve did not converge (relative residual "
                           f"{rn / bn:.2e})")

    def velocity(self) -> Flow:
        """Solve the Onsager saddle point on the current shape.

        The rigid motions are removed by projection: the load is made exactly orthogonal to them
        (it is so analytically, the energies being invariant), the singular but consistent system
        is solved by iterative refinement on the LU of its regularised, quasi-definite
        neighbour (whose solution has no rigid component), and v is projected onto their
        orthogonal complement. Bordering with six dense multiplier columns is mathematically
        equivalent but ruins SuperLU's fill-reducing ordering (measured: 1.3e6 vs 1.6e5 LU
        entries at 412 vertices, 2.0e7 vs 8.7e5 at 1600).

        Returns:
            The :class:`Flow` (velocity, tensions, powers).
        """
        tick = time.perf_counter()
        nv = self.nverts
        gb = self.bending_gradient().reshape(-1)
        gp = self.p_jump * self.volume_gradient().reshape(-1)
        g = gb + gp
        Z = self.rigid_modes()
        rigid = Z.T @ g
        g = g - Z @ rigid
        Mr, d, m = self.saddle_matrix()
        b = np.concatenate([-g, np.zeros(m)])
        sol, its = self._solve(Mr, d, b)
        v = sol[:3 * nv]
        v = v - Z @ (Z.T @ v)
        B = self.divergence_matrix()
        A, _, _ = self.face_geometry()
        Kv = (Mr @ np.concatenate([v, np.zeros(m)]) - d * np.concatenate([v, np.zeros(m)]))
        return Flow(v=v.reshape(-1, 3).copy(), tension=sol[3 * nv:].copy(), rigid=rigid,
                    D=float(v @ Kv[:3 * nv]), dE_b=float(gb @ v), dE_p=float(gp @ v),
                    max_div=float(np.abs(B @ v / A).max()), iterations=its,
                    seconds=time.perf_counter() - tick)

    def step(self, dt: float, *, max_move: float = 0.0,
             flow: Flow | None = None) -> tuple[Flow, float]:
        """One forward-Euler step X <- X + dt v.

        Args:
            dt: Step length (t_c).
            max_move: If > 0, shorten the step so that no vertex moves more than this.
            flow: A solve already made on the current shape (default: solve now).

        Returns:
            (flow at the old shape, the step length used).
        """
        flow = self.velocity() if flow is None else flow
        if max_move > 0:
            vmax = float(np.linalg.norm(flow.v, axis=1).max())
            if vmax * dt > max_move:
                dt = max_move / vmax
        self.x = self.x + dt * flow.v
        return flow, dt
