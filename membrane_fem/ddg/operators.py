"""The discrete operators of the DDG baseline on a closed P1 surface (numpy/scipy).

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
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp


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


class DDGSurface:
    """A closed P1 surface with the DDG geometry, energies, exact gradients and the matrices of
    the dissipation and the area constraint (the shape is ``x``; assign a new array to move it).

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
    """

    def __init__(self, x: np.ndarray, cells: np.ndarray, *, gamma: float = 0.0,
                 kappa_b: float = 1.0, mu: float = 1.0, tension: str = "face",
                 dilatation: float = 0.0) -> None:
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
