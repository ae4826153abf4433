"""Discrete-differential-geometry (DDG) Stokes baseline of the membrane model (numpy/scipy only).

An independent, mesh-based discretisation of the same physical model as the FEniCSx solver, in
the style of Zhu, Saintillan & Chern (JFM 2025) and Mem3DG: flat P1 triangles, the discrete
Rayleighian assembled face by face, explicit (forward Euler) time stepping. It imports no dolfinx.
See ``docs/ddg.md`` for the formulas and the measured accuracy.

Units and conventions (as ``docs/formulation.md``):
    * R = kappa_b = mu = 1 by default; time in t_c = mu R^2 / kappa_b.
    * Meshes are closed and consistently oriented with **outward** face normals
      (``meshes.sphere.sphere_arrays(n, 1)`` is; a reversed mesh is flipped on construction).
    * E_b = kappa_b * int H^2 dA with H the *mean* of the principal curvatures (unit sphere:
      H = 1, E_b = 4 pi; half of Mem3DG's 2 K_b int H^2).
    * E_p = [p] V with [p] = p_out - p_in = 16 pi Gamma kappa_b / R^3; Gamma > 0 deflates.
    * lambda is the multiplier of the area constraint and enters the Rayleighian as
      -sum lambda * (area-weighted divergence), the sign of the FEM's assembled system
      (``-(lambda, div_G w)``). The constraint force is then +lambda grad A, so lambda is minus
      the physical surface tension: on the sphere under [p] > 0 it is lambda = +[p] R / 2
      (a compression; ``tests/test_ddg.py``).

Discretisation (vertex positions X (n, 3), faces f = (a, b, c) counter-clockwise seen from
outside):
    * Face area A_f, unit normal n_f, projector P_f = I - n_f n_f^T, in-plane hat gradients
      g_a = n_f x (x_c - x_b) / (2 A_f) (cyclic), so that dA_f/dx_a = A_f g_a.
    * Strain rate E_f = P_f sym(G_f) P_f with G_f = sum_a v_a (x) g_a; dissipation
      D = 2 mu sum_f A_f E_f : E_f = v^T K v (K sparse, 3n x 3n, symmetric positive semi-definite,
      null space contains the six rigid motions).
    * Incompressibility: A_f div_f v = A_f sum_a g_a . v_a = dA_f/dt = 0 per face (``B`` F x 3n,
      tension P0 per face, the default) or, as an option (``tension="vertex"``), its dual-area
      average per vertex sum_{f ni i} (A_f/3) div_f v = 0 (tension P1 per vertex).
    * Bending (Mem3DG): integrated mean curvature per vertex H~_i = 1/4 sum_{edges ij} l_ij theta_ij
      (theta the signed dihedral angle, > 0 where convex), barycentric dual area
      A_i = sum_{f ni i} A_f / 3, E_b = kappa_b sum_i H~_i^2 / A_i. Its exact gradient is assembled
      from the analytic gradients of edge lengths, dihedral angles and face areas.
    * Volume V = 1/6 sum_f x_a . (x_b x x_c), gradient dV/dx_a = 1/6 sum (x_b x x_c).
    * Each step solves the saddle point

          [ K   -C^T ] [v     ]   [-grad E]
          [-C    0   ] [lambda] = [   0   ]

      (C = B or the vertex-averaged B), which is the stationarity of the Rayleighian
      1/2 v^T K v + grad E . v - lambda^T C v; it implies D + dE/dt = v^T K v + grad E . v = 0
      to round-off. The six rigid motions (translations e_k, rotations e_k x (X - mean X)) span
      its null space; they are removed by projection (load and v made orthogonal to them), which
      is equivalent to six Lagrange multipliers but keeps the matrix sparse (see
      :meth:`DDGMembrane.velocity`). Then X <- X + dt v (forward Euler; bending explicit, so dt
      is limited by the stiffest mesh-scale mode, dt_max ~ 0.17 h^4; see ``docs/ddg.md``).
    * Known limitation: the default per-face (P0) tension partially locks (l = 4 relaxes ~37%
      too slowly on 412-800 vertices); ``tension="vertex"`` does not (docs/ddg.md).
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from membrane_fem import spectral

#: Columns of the DDG time series (the FEM time-series names where they apply).
COLUMNS = ["step", "t", "dt", "area", "volume", "E_b", "E_p", "D", "dE_b", "dE_p", "residual",
           "area_drift", "max_speed"]

#: Scene defaults used by :func:`run_scene` (flat keys, as in ``membrane_fem.scene``).
SCENE_DEFAULTS: dict[str, Any] = {
    "gamma": 0.0,
    "mesh.vertices": 800,
    "initial.kind": "sphere",
    "initial.l": 2,
    "initial.m": 0,
    "initial.amplitude": 0.01,
    "initial.seed": 0,
    "initial.lmax": 0,
    "time.dt": None,
    "time.t_end": None,
    "time.max_move": 0.0,
    "analysis.lmax": 0,
    "analysis.spectrum_lmax": 0,
    "ddg.tension": "face",
    "ddg.kappa_b": 1.0,
    "ddg.mu": 1.0,
    "ddg.dilatation": 0.0,
    "ddg.row_every": 1,
}

#: Forward-Euler stability constant: dt_max ~ STABILITY_C * h^4 with h the mean edge length
#: (measured 0.16-0.21 on the gmsh spheres at Gamma = 0, docs/ddg.md); run_scene's default dt
#: is half of it.
STABILITY_C = 0.16


def pressure_jump(gamma: float, kappa_b: float = 1.0, radius: float = 1.0) -> float:
    """[p] = 16 pi Gamma kappa_b / R^3."""
    return 16.0 * math.pi * gamma * kappa_b / radius**3


def _bincount3(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Sum rows of ``values`` (m, 3) into (n, 3) by ``index`` (m,)."""
    return np.stack([np.bincount(index, values[:, k], minlength=n) for k in range(3)], axis=1)


def edge_topology(cells: np.ndarray) -> np.ndarray:
    """The edges of a closed, consistently oriented triangle mesh with their two faces' opposite
    vertices.

    Returns:
        (E, 4) integer array of (a, b, c, d): the edge runs a -> b in face (a, b, c) and b -> a in
        face (b, a, d); a < b.

    Raises:
        ValueError: If an edge does not have exactly two faces or they disagree in orientation.
    """
    cells = np.asarray(cells, dtype=np.int64)
    p = cells.reshape(-1)
    q = np.roll(cells, -1, axis=1).reshape(-1)
    r = np.roll(cells, -2, axis=1).reshape(-1)
    n = int(cells.max()) + 1
    key = np.minimum(p, q) * n + np.maximum(p, q)
    order = np.argsort(key, kind="stable")
    _, counts = np.unique(key, return_counts=True)
    if np.any(counts != 2):
        raise ValueError("the mesh is not a closed edge-manifold (an edge without two faces)")
    h1, h2 = order[0::2], order[1::2]
    swap = p[h1] > q[h1]
    h1, h2 = np.where(swap, h2, h1), np.where(swap, h1, h2)
    if np.any(p[h1] != q[h2]) or np.any(q[h1] != p[h2]) or np.any(p[h1] > q[h1]):
        raise ValueError("the mesh is not consistently oriented")
    return np.stack([p[h1], q[h1], r[h1], r[h2]], axis=1)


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


class DDGMembrane:
    """A closed P1 membrane with DDG bending, face-wise Stokes dissipation and area constraint.

    Args:
        x: Vertex positions (n, 3), units of R.
        cells: Triangles (F, 3), consistently oriented (flipped if inward).
        gamma: Reduced pressure Gamma = [p] R^3 / (16 pi kappa_b) (>= 0 deflates).
        kappa_b: Bending modulus (E_b = kappa_b int H^2).
        mu: Surface viscosity.
        tension: ``"face"`` (P0 tension, one constraint per face; default) or ``"vertex"``
            (P1 tension, dual-area averaged constraint per vertex).
        dilatation: Dilatational viscosity zeta = dilatation * mu added to the dissipation,
            D += zeta sum_f A_f div_f^2 (default 0). With ``tension="face"`` div_f = 0 and it has
            no effect; with ``tension="vertex"`` it damps the per-face area (checkerboard) modes
            that the vertex-averaged constraint does not see.
        lagged: Reuse the LU factorisation of an earlier shape for iterative refinement while it
            converges within ``refactor_after`` sweeps (the result is the exact solve to
            ``rtol`` either way; default True).
    """

    def __init__(self, x: np.ndarray, cells: np.ndarray, *, gamma: float = 0.0,
                 kappa_b: float = 1.0, mu: float = 1.0, tension: str = "face",
                 dilatation: float = 0.0, lagged: bool = True) -> None:
        if tension not in ("face", "vertex"):
            raise ValueError(f"tension must be 'face' or 'vertex', got {tension!r}")
        x = np.array(x, dtype=float)[:, :3]
        cells = np.array(cells, dtype=np.int64)[:, :3]
        self._geom = None
        used = np.unique(cells)
        if len(used) != len(x) or used[0] != 0 or used[-1] != len(x) - 1:
            raise ValueError("every vertex must belong to a face (no unused nodes)")
        self.x = x
        self.cells = cells
        if self.volume() < 0:
            self.cells = cells[:, [0, 2, 1]].copy()
        self.edges = edge_topology(self.cells)
        self.gamma = float(gamma)
        self.kappa_b = float(kappa_b)
        self.mu = float(mu)
        self.p_jump = pressure_jump(self.gamma, self.kappa_b)
        self.tension = tension
        self.dilatation = float(dilatation)
        self.area0 = self.area()
        self._kidx = self._local_indices()
        self.lagged = bool(lagged)
        self._lu = None
        self.factorisations = 0

    # ------------------------------------------------------------------ geometry
    @property
    def x(self) -> np.ndarray:
        """Vertex positions (n, 3), read-only; assign a new array to move the mesh."""
        return self._x

    @x.setter
    def x(self, value: np.ndarray) -> None:
        value = np.array(value, dtype=float)
        value.setflags(write=False)
        self._x = value
        self._geom = None

    @property
    def nverts(self) -> int:
        return len(self.x)

    @property
    def nfaces(self) -> int:
        return len(self.cells)

    def _corners(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self.cells
        return self.x[c[:, 0]], self.x[c[:, 1]], self.x[c[:, 2]]

    def face_geometry(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Face areas A_f (F,), unit normals n_f (F, 3) and hat gradients g (F, 3 corners, 3)."""
        if self._geom is None:
            self._geom = self._face_geometry()
        return self._geom

    def _face_geometry(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xa, xb, xc = self._corners()
        N = np.cross(xb - xa, xc - xa)
        nrm = np.linalg.norm(N, axis=1)
        A = 0.5 * nrm
        n = N / nrm[:, None]
        e = np.stack([xc - xb, xa - xc, xb - xa], axis=1)  # edge opposite corner k (ccw)
        g = np.cross(n[:, None, :], e) / (2.0 * A)[:, None, None]
        return A, n, g

    def area(self) -> float:
        """Total area sum_f A_f."""
        xa, xb, xc = self._corners()
        return float(0.5 * np.linalg.norm(np.cross(xb - xa, xc - xa), axis=1).sum())

    def volume(self) -> float:
        """Enclosed volume V = 1/6 sum_f x_a . (x_b x x_c)."""
        xa, xb, xc = self._corners()
        return float(np.einsum("ij,ij->", xa, np.cross(xb, xc)) / 6.0)

    def volume_gradient(self) -> np.ndarray:
        """dV/dX (n, 3): dV/dx_a = 1/6 sum_{faces (a,b,c)} x_b x x_c."""
        xa, xb, xc = self._corners()
        c = self.cells
        vals = np.concatenate([np.cross(xb, xc), np.cross(xc, xa), np.cross(xa, xb)]) / 6.0
        return _bincount3(np.concatenate([c[:, 0], c[:, 1], c[:, 2]]), vals, self.nverts)

    def centroid(self) -> np.ndarray:
        """Volume centroid of the enclosed polyhedron (tetrahedra to the origin)."""
        xa, xb, xc = self._corners()
        vt = np.einsum("ij,ij->i", xa, np.cross(xb, xc)) / 6.0
        return (vt[:, None] * (xa + xb + xc)).sum(axis=0) / (4.0 * vt.sum())

    def mean_edge_length(self) -> float:
        a, b = self.edges[:, 0], self.edges[:, 1]
        return float(np.linalg.norm(self.x[b] - self.x[a], axis=1).mean())

    def dual_areas(self) -> np.ndarray:
        """Barycentric dual areas A_i = sum_{f ni i} A_f / 3 (n,)."""
        A, _, _ = self.face_geometry()
        return np.bincount(self.cells.reshape(-1), np.repeat(A / 3.0, 3), minlength=self.nverts)

    def _edge_geometry(self) -> dict[str, np.ndarray]:
        x = self.x
        a, b, c, d = self.edges.T
        xa, xb, xc, xd = x[a], x[b], x[c], x[d]
        t = xb - xa
        ell = np.linalg.norm(t, axis=1)
        e = t / ell[:, None]
        N1 = np.cross(t, xc - xa)
        N2 = np.cross(xa - xb, xd - xb)
        A1 = 0.5 * np.linalg.norm(N1, axis=1)
        A2 = 0.5 * np.linalg.norm(N2, axis=1)
        n1 = N1 / (2.0 * A1)[:, None]
        n2 = N2 / (2.0 * A2)[:, None]
        theta = np.arctan2(np.einsum("ij,ij->i", e, np.cross(n1, n2)),
                           np.einsum("ij,ij->i", n1, n2))
        return dict(xa=xa, xb=xb, xc=xc, xd=xd, ell=ell, e=e, n1=n1, n2=n2, A1=A1, A2=A2,
                    theta=theta)

    def mean_curvature(self) -> tuple[np.ndarray, np.ndarray]:
        """Integrated mean curvature H~_i = 1/4 sum_j l_ij theta_ij and dual areas A_i."""
        g = self._edge_geometry()
        lt = 0.25 * g["ell"] * g["theta"]
        a, b = self.edges[:, 0], self.edges[:, 1]
        Ht = np.bincount(a, lt, minlength=self.nverts) + np.bincount(b, lt, minlength=self.nverts)
        return Ht, self.dual_areas()

    def bending_energy(self) -> float:
        """E_b = kappa_b sum_i H~_i^2 / A_i."""
        Ht, Ai = self.mean_curvature()
        return float(self.kappa_b * np.sum(Ht**2 / Ai))

    def pressure_energy(self) -> float:
        """E_p = [p] V."""
        return self.p_jump * self.volume()

    def bending_gradient(self) -> np.ndarray:
        """Exact dE_b/dX (n, 3) (the bending force is its negative).

        dE_b = sum_e (H_a + H_b)/2 d(l_e theta_e) - sum_f (sum_{i in f} H_i^2 / 3) dA_f,
        H_i = H~_i / A_i, with the dihedral-angle gradients (edge a->b, faces (a,b,c), (b,a,d),
        heights h_c = 2 A_1 / l, h_d = 2 A_2 / l):
        dtheta/dx_c = -n_1/h_c, dtheta/dx_d = -n_2/h_d,
        dtheta/dx_a = -[(x_c - x_b).e / l] n_1/h_c - [(x_d - x_b).e / l] n_2/h_d,
        dtheta/dx_b = +[(x_c - x_a).e / l] n_1/h_c + [(x_d - x_a).e / l] n_2/h_d.
        """
        nv = self.nverts
        g = self._edge_geometry()
        a, b, c, d = self.edges.T
        lt = 0.25 * g["ell"] * g["theta"]
        Ht = np.bincount(a, lt, minlength=nv) + np.bincount(b, lt, minlength=nv)
        A, _, fg = self.face_geometry()
        Ai = np.bincount(self.cells.reshape(-1), np.repeat(A / 3.0, 3), minlength=nv)
        H = Ht / Ai
        ce = 0.5 * (H[a] + H[b])  # dE/d(l theta) per edge
        ell, e, theta = g["ell"], g["e"], g["theta"]
        u1 = g["n1"] * (ell / (2.0 * g["A1"]))[:, None]  # n_1 / h_c
        u2 = g["n2"] * (ell / (2.0 * g["A2"]))[:, None]
        dot = lambda p, q: np.einsum("ij,ij->i", p, q)[:, None]  # noqa: E731
        gth_c = -u1
        gth_d = -u2
        gth_a = -(dot(g["xc"] - g["xb"], e) * u1 + dot(g["xd"] - g["xb"], e) * u2) / ell[:, None]
        gth_b = (dot(g["xc"] - g["xa"], e) * u1 + dot(g["xd"] - g["xa"], e) * u2) / ell[:, None]
        w_l = (ce * theta)[:, None]
        w_t = (ce * ell)[:, None]
        idx = np.concatenate([a, b, c, d])
        vals = np.concatenate([-w_l * e + w_t * gth_a, w_l * e + w_t * gth_b,
                               w_t * gth_c, w_t * gth_d])
        grad = _bincount3(idx, vals, nv)
        # area part: -sum_f wf dA_f, dA_f/dx_k = A_f g_k
        wf = (H[self.cells] ** 2).sum(axis=1) / 3.0
        avals = -(wf * A)[:, None, None] * fg  # (F, 3, 3)
        grad += _bincount3(self.cells.reshape(-1), avals.reshape(-1, 3), nv)
        return self.kappa_b * grad

    def energy_gradient(self) -> np.ndarray:
        """d(E_b + E_p)/dX (n, 3)."""
        return self.bending_gradient() + self.p_jump * self.volume_gradient()

    # ------------------------------------------------------------------ matrices
    def _local_indices(self) -> tuple[np.ndarray, np.ndarray]:
        dof = (3 * self.cells[:, :, None] + np.arange(3)[None, None, :]).reshape(-1, 9)  # (F, 9)
        rows = np.repeat(dof[:, :, None], 9, axis=2)
        cols = np.repeat(dof[:, None, :], 9, axis=1)
        return rows.reshape(-1), cols.reshape(-1)

    def _dissipation_local(self, A: np.ndarray, n: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Per-face blocks K[f, i, j, k, l] of D (see :meth:`dissipation_matrix`)."""
        P = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
        gg = np.einsum("fia,fka->fik", g, g)
        loc = np.einsum("fjl,fik->fijkl", P, gg) + np.einsum("fkj,fil->fijkl", g, g)
        if self.dilatation:
            loc += self.dilatation * np.einsum("fij,fkl->fijkl", g, g)
        loc *= (self.mu * A)[:, None, None, None, None]
        return loc

    def dissipation_matrix(self) -> sp.csr_matrix:
        """K (3n x 3n) with v^T K v = 2 mu sum_f A_f E_f:E_f, E_f = P_f sym(G_f) P_f.

        Local entries K[(i,j),(k,l)] = mu A_f [P_jl (g_i . g_k) + g_kj g_il] (i, k corners,
        j, l components), plus mu A_f dilatation g_ij g_kl with the optional dilatational
        viscosity.
        """
        A, n, g = self.face_geometry()
        loc = self._dissipation_local(A, n, g)
        N = 3 * self.nverts
        rows, cols = self._kidx
        return sp.csr_matrix((loc.reshape(-1), (rows, cols)), shape=(N, N))

    def divergence_matrix(self) -> sp.csr_matrix:
        """B (F x 3n): (B v)_f = A_f div_f v = A_f sum_a g_a . v_a = dA_f/dt."""
        A, _, g = self.face_geometry()
        F = self.nfaces
        rows = np.repeat(np.arange(F), 9)
        cols = (3 * self.cells[:, :, None] + np.arange(3)[None, None, :]).reshape(-1)
        vals = (A[:, None, None] * g).reshape(-1)
        return sp.csr_matrix((vals, (rows, cols)), shape=(F, 3 * self.nverts))

    def constraint_matrix(self) -> sp.csr_matrix:
        """The area constraint C: B (per face) or S B with S_if = 1/3 for i in f (per vertex)."""
        B = self.divergence_matrix()
        if self.tension == "face":
            return B
        F = self.nfaces
        S = sp.csr_matrix((np.full(3 * F, 1.0 / 3.0),
                           (self.cells.reshape(-1), np.repeat(np.arange(F), 3))),
                          shape=(self.nverts, F))
        return (S @ B).tocsr()

    def rigid_modes(self) -> np.ndarray:
        """(3n, 6) orthonormal basis of the rigid velocities (translations, rotations)."""
        r = self.x - self.x.mean(axis=0)
        cols = []
        for k in range(3):
            t = np.zeros_like(r)
            t[:, k] = 1.0
            cols.append(t.reshape(-1))
        for k in range(3):
            ek = np.zeros(3)
            ek[k] = 1.0
            cols.append(np.cross(ek, r).reshape(-1))
        Q, _ = np.linalg.qr(np.stack(cols, axis=1))
        return Q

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


# ---------------------------------------------------------------------- scenes
from membrane_fem.scene import _flatten  # noqa: E402  (nested scene dicts -> "a.b" keys)


def scene_mesh(scene: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """The P1 gmsh sphere of ``mesh.vertices`` with the scene's initial perturbation."""
    from meshes import shapes
    from meshes.sphere import sphere_arrays

    x, cells = sphere_arrays(int(scene["mesh.vertices"]), 1)
    kind = scene["initial.kind"]
    if kind == "mode":
        x = shapes.mode_perturbation(x, int(scene["initial.l"]), int(scene["initial.m"]),
                                     float(scene["initial.amplitude"]))
    elif kind == "noise":
        lmax = int(scene["initial.lmax"]) or shapes.resolution_lmax(len(x))
        x = shapes.noise_perturbation(x, lmax, float(scene["initial.amplitude"]),
                                      int(scene["initial.seed"]))
    elif kind != "sphere":
        raise ValueError(f"initial.kind must be sphere, mode or noise, got {kind!r}")
    return x, cells


def resolve_scene(scene: dict[str, Any]) -> dict[str, Any]:
    """Flatten a (possibly nested) scene dict and fill the DDG defaults."""
    s = dict(SCENE_DEFAULTS)
    s.update(_flatten(scene))
    if s["time.t_end"] is None:
        raise ValueError("the scene needs time.t_end")
    return s


def run_scene(scene: dict[str, Any], out: str | Path | None = None, *,
              x: np.ndarray | None = None, cells: np.ndarray | None = None) -> list[dict]:
    """Run a scene with the DDG model; rows with the FEM time-series column names.

    Keys read (flat ``"a.b"`` or nested): gamma, mesh.vertices, initial.kind ("sphere" | "mode" |
    "noise"), initial.l, initial.m, initial.amplitude, initial.seed, initial.lmax, time.dt
    (default: half the measured forward-Euler limit, 0.08 h^4), time.t_end, time.max_move
    (> 0: step limiter), analysis.lmax, analysis.spectrum_lmax, ddg.tension ("face" | "vertex"),
    ddg.kappa_b, ddg.mu, ddg.dilatation, ddg.row_every (record every k-th step only, and the
    last; default 1).

    Args:
        scene: The scene dict.
        out: If given, a folder to write ``timeseries.csv`` into.
        x: Optional initial vertex positions (overrides the mesh built from the scene).
        cells: Their triangles (with ``x``).

    Returns:
        One row per step 0..N (the state at t and the solve made there): step, t, dt, area,
        volume, E_b, E_p, D, dE_b, dE_p, residual, area_drift, max_speed, and mode_amplitude
        for ``initial.kind = "mode"``, S_l for ``analysis.spectrum_lmax``, plus DDG extras
        max_div and solve_seconds.
    """
    from meshes.shapes import resolution_lmax

    s = resolve_scene(scene)
    if x is None:
        x, cells = scene_mesh(s)
    mem = DDGMembrane(x, cells, gamma=float(s["gamma"]), kappa_b=float(s["ddg.kappa_b"]),
                      mu=float(s["ddg.mu"]), tension=str(s["ddg.tension"]),
                      dilatation=float(s["ddg.dilatation"]))
    dt0 = s["time.dt"]
    if dt0 is None:
        dt0 = 0.5 * STABILITY_C * mem.mean_edge_length() ** 4
    dt0 = float(dt0)
    t_end = float(s["time.t_end"])
    track = s["initial.kind"] == "mode"
    columns = list(COLUMNS)
    lmax = 0
    if track:
        columns.append("mode_amplitude")
        lmax = int(s["analysis.lmax"]) or min(max(int(s["initial.l"]) + 4, 8),
                                              resolution_lmax(mem.nverts))
    slmax = int(s["analysis.spectrum_lmax"])
    if slmax:
        columns += [f"S_{l}" for l in range(2, slmax + 1)]
    columns += ["max_div", "solve_seconds"]
    rows: list[dict] = []
    t, step = 0.0, 0
    tol = 1e-6 * dt0
    every = max(1, int(s["ddg.row_every"]))
    while True:
        flow = mem.velocity()
        if not np.all(np.isfinite(flow.v)):
            raise FloatingPointError(f"DDG run blew up at step {step}, t = {t:.6g} "
                                     f"(dt = {dt0:.3g} above the explicit stability limit?)")
        last = t >= t_end - tol
        if step % every and not last:
            dt = min(dt0, t_end - t)
            _, dt = mem.step(dt, max_move=float(s["time.max_move"]), flow=flow)
            t += dt
            step += 1
            continue
        row: dict[str, float] = {
            "step": step, "t": t, "dt": dt0, "area": mem.area(), "volume": mem.volume(),
            "E_b": mem.bending_energy(), "E_p": mem.pressure_energy(), "D": flow.D,
            "dE_b": flow.dE_b, "dE_p": flow.dE_p, "residual": flow.residual,
            "max_speed": float(np.linalg.norm(flow.v, axis=1).max()),
            "max_div": flow.max_div, "solve_seconds": flow.seconds}
        row["area_drift"] = row["area"] / mem.area0 - 1.0
        if track or slmax:
            c0 = mem.centroid()
        if track:
            c = spectral.fit_coefficients(mem.x, c0, lmax)
            row["mode_amplitude"] = spectral.coefficient(c, int(s["initial.l"]),
                                                         int(s["initial.m"]))
        if slmax:
            S = spectral.power_spectrum(spectral.fit_coefficients(mem.x, c0, slmax), slmax)
            row.update({f"S_{l}": float(S[l]) for l in range(2, slmax + 1)})
        if not np.isfinite(row["E_b"]) or not np.isfinite(row["D"]):
            raise FloatingPointError(f"DDG run blew up at step {step}, t = {t:.6g} "
                                     f"(dt = {dt0:.3g} above the explicit stability limit?)")
        if last:
            rows.append(row)
            break
        dt = min(dt0, t_end - t)
        _, dt = mem.step(dt, max_move=float(s["time.max_move"]), flow=flow)
        row["dt"] = dt
        rows.append(row)
        t += dt
        step += 1
    if out is not None:
        folder = Path(out)
        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / "timeseries.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(columns)
            for r in rows:
                w.writerow([repr(float(r.get(col, float("nan")))) for col in columns])
    return rows


def stability_limit(mem: DDGMembrane, *, tol: float = 1e-3, seed: int = 0) -> tuple[float, float]:
    """Forward-Euler stability limit dt_max = 2 / rho(J) of the current shape.

    J = dv/dX is the Jacobian of the velocity map (a constrained gradient flow: its eigenvalues
    are real and <= 0); its eigenvalue of largest modulus is found by ARPACK (``eigs``) with
    central finite-difference Jacobian-vector products (two solves each, cheap with the lagged
    LU). Plain power iteration converges too slowly here (the top of the spectrum is dense) and
    overestimated dt_max by ~2x for ``tension="vertex"``.

    Returns:
        (dt_max, rho).
    """
    x0 = mem.x.copy()
    eps = 1e-6 * mem.mean_edge_length()
    size = x0.size

    def jv(w: np.ndarray) -> np.ndarray:
        w = np.real(w).reshape(x0.shape)
        mem.x = x0 + eps * w
        vp = mem.velocity().v
        mem.x = x0 - eps * w
        vm = mem.velocity().v
        return ((vp - vm) / (2.0 * eps)).reshape(-1)

    v0 = np.random.default_rng(seed).standard_normal(size)
    try:
        op = spla.LinearOperator((size, size), matvec=jv, dtype=float)
        vals = spla.eigs(op, k=1, which="LM", tol=tol, v0=v0, ncv=24,
                         return_eigenvectors=False)
    finally:
        mem.x = x0
    rho = float(np.abs(vals).max())
    return 2.0 / rho, rho


def linear_mode_rate(l: int, vertices: int, dt: float, t_end: float, *, skip: float = 0.0,
                     m: int = 0, gamma: float = 0.0, amplitude: float = 1e-3,
                     tension: str = "face", dilatation: float = 0.0,
                     row_every: int = 1) -> tuple[float, dict[str, Any]]:
    """Linear rate of mode (l, m) from a +amplitude / -amplitude pair of runs.

    The gmsh sphere is not a discrete equilibrium: it relaxes by itself, and that motion has a
    Y_lm component of the order of 1e-4 (412 vertices), comparable to a small mode amplitude.
    Half the difference of the two runs' ``mode_amplitude`` cancels it and every even order in
    the amplitude (the O(eps) fitting bias of even l), leaving the linear response;
    ``spectral.fit_rate`` is applied to it for t >= skip.

    Returns:
        (rate, info) with info holding t, both amplitude series, wall seconds, steps.
    """
    series = {}
    tick = time.perf_counter()
    for sign in (1.0, -1.0):
        rows = run_scene({"gamma": gamma, "mesh.vertices": vertices, "initial.kind": "mode",
                          "initial.l": l, "initial.m": m, "initial.amplitude": sign * amplitude,
                          "time.dt": dt, "time.t_end": t_end, "ddg.tension": tension,
                          "ddg.dilatation": dilatation,
                          "ddg.row_every": row_every})
        series[sign] = rows
    wall = time.perf_counter() - tick
    t = np.array([r["t"] for r in series[1.0]])
    ap = np.array([r["mode_amplitude"] for r in series[1.0]])
    am = np.array([r["mode_amplitude"] for r in series[-1.0]])
    odd = 0.5 * (ap - am)
    sel = t >= skip - 1e-12
    rate = spectral.fit_rate(t[sel], odd[sel])
    res = max(abs(r["residual"]) / max(abs(r["D"]), 1e-300) for r in series[1.0])
    info = {"t": t, "plus": ap, "minus": am, "seconds": wall,
            "steps": int(series[1.0][-1]["step"]),
            "max_residual_over_D": res, "final_area_drift": series[1.0][-1]["area_drift"],
            "max_div": max(r["max_div"] for r in series[1.0])}
    return rate, info
