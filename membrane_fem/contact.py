"""Self-contact: the tangent-point repulsion on a KD-tree with adaptive local subdivision.

No UFL here: the contact force is computed on quadrature points of the surface and returned to
the geometry nodes as a nodal force, which the solver takes as a load (``MembraneSolver.solve``).

Energy (docs/formulation.md, "Self-contact"; Sassen et al. 2024; the paper's Methods)::

    E_c = xi sum_p sum_{q != p, |y_p - y_q| < r_c} w_p w_q |nu_p . (y_p - y_q)|^alpha
                                                              / |y_p - y_q|^(2 alpha)

Sign convention: ``xi >= 0``, so ``E_c >= 0`` and grows as two sheets approach; the contact force
``f = -dE_c/dX`` repels. (The paper's ``xi = -8.89e-7 Gamma`` is the same magnitude with the
opposite sign convention.) Units: lengths in R, energy in kappa_b, so ``xi`` carries
``kappa_b R^(4 - alpha)``.

Quadrature: vertex quadrature with barycentric weights, ``w_p = sum_faces |face|/3``, and
area-weighted unit normals ``nu_p``. A subdivided face puts its points at the corners of its four
children (positions and normals from the parent face's geometry map, so P2 meshes give points
on the curved surface). Points are identified across faces and ranks by a canonical key (the
global ids of the parent face's corners with nonzero integer barycentric coordinates).

Force: the exact derivative of E_c with respect to the point positions, holding the normals
``nu_p`` and weights ``w_p`` fixed ("frozen-geometry" gradient; it includes both slots of every
pair, i.e. it is the paper's one-sided force plus its reaction). The neglected normal and
weight variations are measured in tests/test_contact.py and docs/formulation.md. The point
gradient goes back to the geometry nodes by the transpose of the geometry map, which is exact:
``dE/dX_a = sum_p N_a(xi_p) dE/dy_p``.

Adaptive refinement (the paper's algorithm): a detection pass with ``alpha_detect`` (3) on the
current points flags faces where the detection force per unit area exceeds ``flag_pressure``;
flagged faces are split into four, up to ``depth`` times; the force with ``alpha`` (4) is then
computed on the final points. ``depth = 0``: no refinement, ``alpha`` on the vertices. Level l
flags against 2^(l (alpha_detect - 1)) ``flag_pressure``, the force per area of two flat sheets
2^l times closer: a face is split again only where the sheets are close on the scale of its
children's spacing.

MPI: each rank contributes the points of its owned cells, exchanges the contributions that lie
within ``r_c`` of another rank's bounding box, merges them by key, and computes complete forces
for every point it contributes to. Each point's energy and node force is counted once, by the
lowest contributing rank. The result does not depend on the partition (up to round-off).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from mpi4py import MPI
from scipy.spatial import cKDTree

from membrane_fem import _backend

_backend.require_dolfinx()

import basix
from dolfinx import la

from membrane_fem.geometry import geometry_dofmap, geometry_order

#: The paper's contact strength per unit Gamma (magnitude), Methods.
XI_PER_GAMMA_PAPER = 8.89e-7


def flat_sheet_pressure(xi: float, alpha: float, gap: float) -> float:
    """Repulsive force per unit area between two parallel planes ``gap`` apart (both slots).

    ``E/A = 2 pi xi gap^(2 - alpha) / (alpha - 1)`` (no cutoff), so
    ``P = 2 pi xi (alpha - 2) / (alpha - 1) gap^(1 - alpha)``.
    """
    return 2.0 * np.pi * xi * (alpha - 2.0) / (alpha - 1.0) * gap ** (1.0 - alpha)


def xi_for_gap(pressure: float, alpha: float, gap: float) -> float:
    """The strength at which two parallel planes pushed by ``pressure`` rest ``gap`` apart."""
    return pressure / flat_sheet_pressure(1.0, alpha, gap)


@dataclasses.dataclass(frozen=True)
class ContactParams:
    """Parameters of the tangent-point contact (units: R, kappa_b).

    Attributes:
        xi: Strength (>= 0).
        cutoff: Pairs further apart than this are dropped (r_c, default 0.15 R).
        alpha: Exponent of the applied force (paper: 4).
        alpha_detect: Exponent of the detection pass (paper: 3).
        depth: Maximum number of nested 1->4 subdivisions of flagged faces (0: none).
        flag_pressure: A face is subdivided where the detection force per unit area at one of its
            points exceeds this (units kappa_b / R^3); at level l, 2^(l (alpha_detect - 1))
            times this.
        taper: The outer fraction of r_c over which each pair's kernel is brought smoothly to
            zero (a C^2 quintic step, :func:`taper`); 0 drops pairs at r_c (the paper's
            truncation), and a pair entering the cutoff then brings its force at once.
    """

    xi: float
    cutoff: float = 0.15
    alpha: float = 4.0
    alpha_detect: float = 3.0
    depth: int = 1
    flag_pressure: float = 0.05
    taper: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.xi) and self.xi >= 0):
            raise ValueError(f"contact xi must be finite and >= 0, got {self.xi}")
        if not (np.isfinite(self.cutoff) and self.cutoff > 0):
            raise ValueError(f"contact cutoff must be > 0, got {self.cutoff}")
        if not (self.alpha > 2 and self.alpha_detect > 2):
            raise ValueError("contact exponents must be > 2 (the energy of two sheets diverges "
                             "with the gap only for alpha > 2)")
        if not 0 <= self.depth <= 6:
            raise ValueError(f"contact depth must be in [0, 6], got {self.depth}")
        if not (np.isfinite(self.taper) and 0.0 <= self.taper < 1.0):
            raise ValueError(f"contact taper must be in [0, 1), got {self.taper}")


@dataclasses.dataclass
class ContactResult:
    """One contact evaluation.

    Attributes:
        energy: E_c (global, all ranks).
        node_grad: dE_c/dX on the local geometry nodes (owned and ghost), shape (n_nodes, 3).
        npoints: Quadrature points of the final level (global).
        npairs: Pairs within the cutoff evaluated on the final level (global).
        nflagged: Faces of the coarse mesh subdivided at least once (global).
        max_pressure: Largest contact force per unit area at a point (global).
        seconds: Wall time of the evaluation on this rank.
    """

    energy: float
    node_grad: np.ndarray
    npoints: int
    npairs: int
    nflagged: int
    max_pressure: float
    seconds: float


@dataclasses.dataclass
class _Points:
    """Merged quadrature points of one level (those this rank knows about)."""

    y: np.ndarray  # (n, 3) positions
    nu: np.ndarray  # (n, 3) unit normals
    w: np.ndarray  # (n,) weights (areas)
    local: np.ndarray  # (n,) bool: this rank contributes to the point (its force is complete)
    owned: np.ndarray  # (n,) bool: this rank counts the point's energy and node force
    contrib_point: np.ndarray  # (c,) merged point of each of this rank's contributions
    rows: np.ndarray | None = None  # (n, 3) global velocity rows of each point's nearest node
    key: np.ndarray | None = None  # (n, 6) canonical keys, in lexicographic order


@dataclasses.dataclass
class ContactSet:
    """The discrete choices of one evaluation: which faces were subdivided and which point pairs
    were within the cutoff. :meth:`TangentPointContact.evaluate` with ``hold=`` reuses them, so
    that E_c is a smooth function of the positions (no pair crosses r_c, no face changes level).

    Attributes:
        flags: The subdivision flags of each level (as ``evaluate(flags=...)``).
        pair_keys: (m, 2, 6) canonical keys of the two points of each final-level pair this
            rank evaluated.
        point_keys: The keys of the final level's points, in their order, and ``pairs`` the
            pairs as indices into them: an evaluation whose points have the same keys (the
            same subdivision and, on one rank, always) takes the pairs as they are instead of
            matching their keys.
    """

    flags: list[np.ndarray]
    pair_keys: np.ndarray
    point_keys: np.ndarray | None = None
    pairs: np.ndarray | None = None


class TangentPointContact:
    """Tangent-point self-contact on a dolfinx surface mesh (P1 or P2 geometry).

    Args:
        mesh: The moving surface mesh; positions are read from ``mesh.geometry.x`` per call.
        params: Contact parameters.
    """

    def __init__(self, mesh, params: ContactParams) -> None:
        self.mesh = mesh
        self.params = params
        self.comm: MPI.Comm = mesh.comm
        self.order = geometry_order(mesh)
        self.element = basix.create_element(basix.ElementFamily.P, basix.CellType.triangle,
                                            self.order, basix.LagrangeVariant.equispaced)
        ncells = mesh.topology.index_map(2).size_local
        self.dofmap = np.asarray(geometry_dofmap(mesh))[:ncells]
        gid = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
        self.corner_gid = gid[self.dofmap[:, :3]]
        self.Q = 2 ** params.depth  # integer barycentric denominator
        self.imap = mesh.geometry.index_map()
        self._grad_vec = la.vector(self.imap, 3)
        self._geom: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        #: Global rows of the velocity unknowns at each local geometry node (for stiffness()).
        self.node_rows: np.ndarray | None = None
        self._last: tuple[_Points, np.ndarray] | None = None

    def set_node_rows(self, rows: np.ndarray) -> None:
        """Global matrix rows (n_nodes_local_with_ghosts, 3) of the velocity at each geometry
        node; needed by :meth:`stiffness`."""
        self.node_rows = np.asarray(rows, dtype=np.int64).reshape(-1, 3)

    # ---------------------------------------------------------------- geometry of subfaces
    def _level0(self) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.dofmap)
        corners = np.broadcast_to(np.eye(3, dtype=np.int64) * self.Q, (n, 3, 3)).copy()
        return np.arange(n), corners

    def _map(self, cells: np.ndarray, bary: np.ndarray):
        """Positions, unit normals and area elements at integer barycentric points."""
        lam = bary / float(self.Q)
        ref = lam[:, 1:3]  # basix reference triangle: v0 = (0,0), v1 = (1,0), v2 = (0,1)
        tab = self.element.tabulate(1, np.ascontiguousarray(ref))
        phi, dphi = tab[0, :, :, 0], tab[1:3, :, :, 0]
        X = self.mesh.geometry.x[self.dofmap[cells]]  # (n, ndofs, 3)
        y = np.einsum("na,nai->ni", phi, X)
        t1 = np.einsum("na,nai->ni", dphi[0], X)
        t2 = np.einsum("na,nai->ni", dphi[1], X)
        nrm = np.cross(t1, t2)
        jac = np.linalg.norm(nrm, axis=1)
        return y, nrm / jac[:, None], jac, phi

    def _subface_areas(self, cells: np.ndarray, corners: np.ndarray) -> np.ndarray:
        """Areas of subfaces (3-point Gauss rule on the parent face's map)."""
        S = len(cells)
        if S == 0:
            return np.zeros(0)
        gauss = np.array([[4, 1, 1], [1, 4, 1], [1, 1, 4]]) / 6.0
        # barycentric (w.r.t. the parent) of the Gauss points: sum_k g_k corner_k
        pts = np.einsum("gk,skj->sgj", gauss, corners.astype(float)).reshape(-1, 3)
        _, _, jac, _ = self._map(np.repeat(cells, 3), pts)
        e1 = (corners[:, 1] - corners[:, 0])[:, 1:]
        e2 = (corners[:, 2] - corners[:, 0])[:, 1:]
        ref_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) / self.Q**2
        return ref_area * jac.reshape(S, 3).mean(axis=1)

    def _keys(self, cells: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """Canonical point keys (g0, b0, g1, b1, g2, b2): corners with b > 0 sorted by global id."""
        g = self.corner_gid[cells]
        big = np.iinfo(np.int64).max
        order = np.argsort(np.where(bary > 0, g, big), axis=1, kind="stable")
        gs = np.take_along_axis(g, order, axis=1)
        bs = np.take_along_axis(bary, order, axis=1)
        gs = np.where(bs > 0, gs, -1)
        return np.stack([gs[:, 0], bs[:, 0], gs[:, 1], bs[:, 1], gs[:, 2], bs[:, 2]], axis=1)

    # ---------------------------------------------------------------- points of a level
    def _points(self, cells: np.ndarray, corners: np.ndarray):
        """Merge the corner contributions of the subfaces (cells, corners) across ranks."""
        S = len(cells)
        ccell = np.repeat(cells, 3)
        cbary = corners.reshape(-1, 3)
        area = self._subface_areas(cells, corners)
        if S:
            y, nu, _, phi = self._map(ccell, cbary)
        else:
            y, nu, phi = np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, self.dofmap.shape[1]))
        w = np.repeat(area / 3.0, 3)
        mine = {"key": self._keys(ccell, cbary), "y": y, "wn": nu * w[:, None], "w": w,
                "rank": np.full(len(w), self.comm.rank, dtype=np.int64)}
        if self.node_rows is not None:  # nearest node: exact for vertices and edge midpoints
            near = self.dofmap[ccell, np.argmax(phi, axis=1)] if S else np.zeros(0, np.int64)
            mine["rows"] = self.node_rows[near]
        parts = [mine]
        if self.comm.size > 1:
            parts += self._exchange(mine)
        key = np.concatenate([q["key"] for q in parts])
        ally = np.concatenate([q["y"] for q in parts])
        allwn = np.concatenate([q["wn"] for q in parts])
        allw = np.concatenate([q["w"] for q in parts])
        rank = np.concatenate([q["rank"] for q in parts])
        inv, first = _group(key)
        n = len(first)
        wsum = np.bincount(inv, allw, minlength=n)
        wn = np.stack([np.bincount(inv, allwn[:, k], minlength=n) for k in range(3)], axis=1)
        nu_p = wn / np.maximum(np.linalg.norm(wn, axis=1), 1e-300)[:, None]
        owner = np.full(n, np.iinfo(np.int64).max)
        np.minimum.at(owner, inv, rank)
        local = np.zeros(n, dtype=bool)
        local[inv[: len(w)]] = True
        pts = _Points(y=ally[first], nu=nu_p, w=wsum, local=local,
                      owned=owner == self.comm.rank, contrib_point=inv[: len(w)],
                      key=key[first])
        if self.node_rows is not None:
            pts.rows = np.concatenate([q["rows"] for q in parts])[first]
        return pts, ccell, phi

    def _exchange(self, mine: dict) -> list[dict]:
        """Send each rank the contributions within the cutoff of its bounding box."""
        comm = self.comm
        y = mine["y"]
        box = (np.vstack([y.min(axis=0), y.max(axis=0)]) if len(y)
               else np.array([[np.inf] * 3, [-np.inf] * 3]))
        boxes = comm.allgather(box)
        margin = 1.01 * self.params.cutoff + 1e-12
        out = []
        for r, b in enumerate(boxes):
            if r == comm.rank:
                out.append(None)
                continue
            sel = np.all((y >= b[0] - margin) & (y <= b[1] + margin), axis=1)
            out.append({k: v[sel] for k, v in mine.items()})
        got = comm.alltoall(out)
        return [g for r, g in enumerate(got) if r != comm.rank and len(g["w"])]

    # ---------------------------------------------------------------- kernel
    def _pairs(self, pts: _Points) -> np.ndarray:
        if len(pts.y) < 2:
            return np.zeros((0, 2), dtype=np.int64)
        pairs = cKDTree(pts.y).query_pairs(self.params.cutoff, output_type="ndarray")
        keep = pts.local[pairs[:, 0]] | pts.local[pairs[:, 1]]
        return pairs[keep]

    def _held_pairs(self, pts: _Points, pair_keys: np.ndarray) -> np.ndarray:
        """The pairs of ``pair_keys`` among the points ``pts`` (pairs with a point this rank no
        longer knows are dropped), whatever their distance now."""
        if len(pair_keys) == 0 or len(pts.y) == 0:
            return np.zeros((0, 2), dtype=np.int64)
        void = np.dtype((np.void, 6 * pts.key.dtype.itemsize))
        known = np.ascontiguousarray(pts.key).view(void).ravel()
        order = np.argsort(known)
        want = np.ascontiguousarray(pair_keys.reshape(-1, 6), dtype=pts.key.dtype).view(void)
        pos = np.minimum(np.searchsorted(known[order], want.ravel()), len(known) - 1)
        idx = np.where(known[order[pos]] == want.ravel(), order[pos], -1).reshape(-1, 2)
        pairs = idx[(idx >= 0).all(axis=1)]
        keep = pts.local[pairs[:, 0]] | pts.local[pairs[:, 1]]
        return pairs[keep]

    def held(self) -> ContactSet:
        """The subdivision and the pair list of the last :meth:`evaluate`, for ``hold=``."""
        if self._last is None:
            raise RuntimeError("held() needs an evaluate() first")
        pts, pairs = self._last
        return ContactSet(flags=[f.copy() for f in self.last_flags],
                          pair_keys=np.stack([pts.key[pairs[:, 0]], pts.key[pairs[:, 1]]], axis=1),
                          point_keys=pts.key, pairs=pairs)

    def _kernel(self, pts: _Points, pairs: np.ndarray, alpha: float):
        """Energy share of this rank and the point gradient (complete on local points)."""
        i, j = pairs[:, 0], pairs[:, 1]
        d = pts.y[i] - pts.y[j]
        nu_i, nu_j = pts.nu[i], pts.nu[j]
        r2 = np.einsum("ij,ij->i", d, d)
        s_ij = np.einsum("ij,ij->i", nu_i, d)
        s_ji = -np.einsum("ij,ij->i", nu_j, d)
        inv = _power(1.0 / r2, alpha)  # r^(-2 alpha)
        # p = sgn(s) |s|^(alpha - 1), so that K = |s|^alpha / r^(2 alpha) = s p inv
        p_ij = s_ij * _power(np.abs(s_ij), alpha - 2.0)
        p_ji = s_ji * _power(np.abs(s_ji), alpha - 2.0)
        K_ij = s_ij * p_ij * inv
        K_ji = s_ji * p_ji * inv
        ww = self.params.xi * pts.w[i] * pts.w[j]
        # d/dy_i [K_ij + K_ji] with d = y_i - y_j: ds_ij/dy_i = nu_i, ds_ji/dy_i = -nu_j,
        # dr2/dy_i = 2 d:  alpha r^(-2 alpha) (p_ij nu_i - p_ji nu_j) - 2 alpha (K_ij + K_ji) d / r2
        c1 = alpha * ww * inv
        c3 = -2.0 * alpha * ww * (K_ij + K_ji) / r2
        if self.params.taper:  # K phi(r): grad = phi grad K + K phi'(r) d / r
            r = np.sqrt(r2)
            phi, dphi, _ = taper(r, self.params.cutoff, self.params.taper)
            c3 = phi * c3 + ww * (K_ij + K_ji) * dphi / r
            c1 = phi * c1
            ww = ww * phi
        energy = float(np.dot(ww, pts.owned[i] * K_ij + pts.owned[j] * K_ji))
        g = (c1[:, None] * (p_ij[:, None] * nu_i - p_ji[:, None] * nu_j) + c3[:, None] * d)
        n = len(pts.w)
        grad = np.stack([np.bincount(i, g[:, k], minlength=n) - np.bincount(j, g[:, k], minlength=n)
                         for k in range(3)], axis=1)
        return energy, grad

    # ---------------------------------------------------------------- the algorithm
    def evaluate(self, *, flags: list[np.ndarray] | None = None, frozen: bool = False,
                 hold: ContactSet | None = None) -> ContactResult:
        """Energy and node gradient at the current positions.

        Args:
            flags: Optional fixed refinement (one boolean array per level, over that level's
                subfaces), e.g. to take finite differences with the subdivision frozen. Default:
                detected with the ``alpha_detect`` pass.
            frozen: Reuse the normals and weights of the previous evaluation (same ``flags``),
                so that the returned gradient is the exact gradient of the returned energy.
                For consistency tests only.
            hold: The subdivision and pairs of an earlier evaluation (:meth:`held`), kept
                instead of detected: the energy of the same discrete contact model, continuous
                in the positions. The step's error estimate uses it (membrane_fem/simulation.py).
        """
        tick = time.perf_counter()
        p = self.params
        if hold is not None:
            flags = hold.flags
        cells, corners = self._level0()
        self.last_flags: list[np.ndarray] = []
        flagged_cells = np.zeros(len(self.dofmap), dtype=bool)
        for level in range(p.depth + 1):
            pts, ccell, phi = self._points(cells, corners)
            if frozen:
                pts.nu, pts.w = self._geom[level]
            else:
                self._geom[level] = (pts.nu, pts.w)
            pairs = None
            final = level == p.depth
            if not final:
                if flags is not None:
                    flag = flags[level]
                else:  # detection pass
                    pairs = self._pairs(pts)
                    _, gdet = self._kernel(pts, pairs, p.alpha_detect)
                    press = np.linalg.norm(gdet, axis=1) / np.maximum(pts.w, 1e-300)
                    grade = 2.0 ** (level * (p.alpha_detect - 1.0))  # sheets 2^level closer
                    hot = pts.local & (press > p.flag_pressure * grade)
                    flag = hot[pts.contrib_point].reshape(-1, 3).any(axis=1)
                self.last_flags.append(flag)
                final = not self.comm.allreduce(bool(flag.any()), op=MPI.LOR)
            if final:
                if hold is not None and hold.pairs is not None and _same_keys(pts.key,
                                                                              hold.point_keys):
                    pairs = hold.pairs
                elif hold is not None:
                    pairs = self._held_pairs(pts, hold.pair_keys)
                elif pairs is None:
                    pairs = self._pairs(pts)
                break
            flagged_cells[cells[flag]] = True
            cells, corners = _split(cells, corners, flag)
        energy, grad = self._kernel(pts, pairs, p.alpha)
        self._last = (pts, pairs)
        # node gradient: transpose of the geometry map, once per point (by its owner), using the
        # first of this rank's contributions to that point
        ncon = len(pts.contrib_point)
        first = np.full(len(pts.w), -1)
        first[pts.contrib_point[::-1]] = np.arange(ncon)[::-1]
        use = np.flatnonzero(pts.owned & (first >= 0))
        c = first[use]
        nodes = self.dofmap[ccell[c]]  # (m, ndofs)
        contrib = phi[c][:, :, None] * grad[use][:, None, :]  # (m, ndofs, 3)
        nn = self.imap.size_local + self.imap.num_ghosts
        node_grad = np.stack([np.bincount(nodes.ravel(), contrib[:, :, k].ravel(), minlength=nn)
                              for k in range(3)], axis=1)
        vec = self._grad_vec
        vec.array[:] = node_grad.ravel()
        vec.scatter_reverse(la.InsertMode.add)
        vec.scatter_forward()
        node_grad = vec.array.reshape(-1, 3).copy()
        press = np.linalg.norm(grad, axis=1) / np.maximum(pts.w, 1e-300)
        comm = self.comm
        return ContactResult(
            energy=comm.allreduce(energy, op=MPI.SUM),
            node_grad=node_grad,
            npoints=comm.allreduce(int(pts.owned.sum()), op=MPI.SUM),
            npairs=int(round(comm.allreduce(
                0.5 * float(np.sum(pts.owned[pairs[:, 0]]) + np.sum(pts.owned[pairs[:, 1]])),
                op=MPI.SUM))),
            nflagged=comm.allreduce(int(flagged_cells.sum()), op=MPI.SUM),
            max_pressure=comm.allreduce(float(press[pts.owned].max(initial=0.0)), op=MPI.MAX),
            seconds=time.perf_counter() - tick)

    # ---------------------------------------------------------------- linearisation
    def stiffness(self, rel_cut: float = 1e-2,
                  positive: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """This rank's share of the contact stiffness at the last :meth:`evaluate`, as COO.

        The Hessian of E_c with respect to the final-level point positions (frozen normals and
        weights, as the force), each pair's term projected onto its positive semi-definite part,
        lumped to each point's nearest geometry node (exact for vertex and edge-midpoint points,
        i.e. for ``depth <= 1``) and returned as entries (rows, cols, values) in the global
        velocity rows set by :meth:`set_node_rows`. Summed over ranks (duplicates add), it is
        the matrix H with ``f(X + dX) ~ f(X) - H dX`` in the contacting directions. Only facing
        pairs (``nu_i . nu_j < 0``) enter, and pair terms whose Hessian (a bound on its
        Frobenius norm) is below ``rel_cut`` of the largest are left out. ``positive=False``
        keeps the exact (indefinite) pair Hessians, for tests. The solver adds ``dt H`` to the
        velocity block (linearly implicit contact, docs/formulation.md).
        """
        if self.node_rows is None:
            raise RuntimeError("stiffness() needs set_node_rows() before evaluate()")
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
        if self._last is None:
            return empty
        pts, pairs = self._last
        alpha = self.params.alpha
        # facing pairs only (opposed normals): two sheets in contact. Pairs on one smooth sheet
        # (nu_i . nu_j > 0) carry no contact stiffness; including them would change the
        # dynamics of an uncontacted shape at O(dt) and fill the matrix everywhere.
        pairs = pairs[np.einsum("ij,ij->i", pts.nu[pairs[:, 0]], pts.nu[pairs[:, 1]]) < 0.0]
        i, j = pairs[:, 0], pairs[:, 1]
        d = pts.y[i] - pts.y[j]
        ww = self.params.xi * pts.w[i] * pts.w[j]
        # the two slots of each pair: K(d; nu_i) counted by i's owner, K(-d; nu_j) by j's
        slots = [(pts.owned[i], d, pts.nu[i]), (pts.owned[j], -d, pts.nu[j])]
        tp = (self.params.cutoff, self.params.taper) if self.params.taper else None
        full = [ww[:, None] * np.stack(_hessian_coefficients(dd, nu, alpha, tp), axis=1)
                for _, dd, nu in slots]
        r = np.sqrt(np.einsum("ij,ij->i", d, d))
        # a bound on the Frobenius norm of each slot's Hessian (|nu| = 1), of both slots
        # whoever owns them, so that every rank keeps the same pairs as one rank would
        size = np.maximum(*[np.abs(cf) @ np.array([1.0, 0.0, 0.0, np.sqrt(3.0)])
                            + 2.0 * np.abs(cf[:, 1]) * r + np.abs(cf[:, 2]) * r * r
                            for cf in full])
        coef = [(own[:, None] * cf, dd, nu) for cf, (own, dd, nu) in zip(full, slots, strict=True)]
        top = self.comm.allreduce(float(size.max(initial=0.0)), op=MPI.MAX)
        keep = size > rel_cut * top
        if not top or not keep.any():
            return empty
        if positive:
            h = sum(_psd_hessian(cf[keep], dd[keep], nu[keep]) for cf, dd, nu in coef)
        else:
            h = sum(_from_coefficients(cf[keep], dd[keep], nu[keep])
                    for cf, dd, nu in coef)
        ri, rj = pts.rows[i[keep]], pts.rows[j[keep]]
        # diagonal blocks summed per node row triple; the two off-diagonal blocks per pair
        nodes, inv = np.unique(np.concatenate([ri[:, 0], rj[:, 0]]), return_inverse=True)
        hd = np.concatenate([h, h]).reshape(-1, 9)
        diag = np.stack([np.bincount(inv, hd[:, k], minlength=len(nodes)) for k in range(9)],
                        axis=1).reshape(-1, 3, 3)
        base = np.concatenate([ri, rj])[np.unique(inv, return_index=True)[1]]
        blocks = [(base, base, diag), (ri, rj, -h), (rj, ri, -h)]
        rows = [np.broadcast_to(R[:, :, None], v.shape).ravel() for R, _, v in blocks]
        cols = [np.broadcast_to(C[:, None, :], v.shape).ravel() for _, C, v in blocks]
        return (np.concatenate(rows), np.concatenate(cols),
                np.concatenate([v.ravel() for _, _, v in blocks]))


def _hessian_coefficients(d: np.ndarray, nu: np.ndarray, alpha: float,
                          tapered: tuple[float, float] | None = None):
    """(a, b, c, e) with Hess_d K = a nu nu^T + b (nu d^T + d nu^T) + c d d^T + e I.

    K = |nu . d|^alpha / |d|^(2 alpha); with s = nu . d, r^2 = d . d, p = sgn(s)|s|^(alpha-1),
    inv = r^(-2 alpha), K = s p inv: a = alpha(alpha-1) inv |s|^(alpha-2),
    b = -2 alpha^2 inv p / r^2, c = 4 alpha(alpha+1) K / r^4, e = -2 alpha K / r^2.
    ``tapered`` = (r_c, taper): the Hessian of K phi(r) instead (:func:`taper`). With
    grad K = g_nu nu + g_d d (g_nu = alpha inv p, g_d = -2 alpha K / r^2) it is
    phi Hess K + (phi'/r)(grad K d^T + d grad K^T) + K (phi''/r^2 - phi'/r^3) d d^T
    + K (phi'/r) I (both checked against finite differences in tests/test_contact.py).
    """
    r2 = np.einsum("ij,ij->i", d, d)
    s = np.einsum("ij,ij->i", nu, d)
    inv = _power(1.0 / r2, alpha)
    q = _power(np.abs(s), alpha - 2.0)
    K = s * s * q * inv
    a, b = alpha * (alpha - 1.0) * inv * q, -2.0 * alpha**2 * inv * s * q / r2
    c, e = 4.0 * alpha * (alpha + 1.0) * K / r2**2, -2.0 * alpha * K / r2
    if tapered is None:
        return a, b, c, e
    r = np.sqrt(r2)
    phi, dphi, ddphi = taper(r, *tapered)
    g_nu, g_d = alpha * inv * s * q, e  # grad K = g_nu nu + g_d d
    return (phi * a, phi * b + dphi / r * g_nu,
            phi * c + 2.0 * dphi / r * g_d + K * (ddphi / r2 - dphi / (r2 * r)),
            phi * e + K * dphi / r)


def taper(r: np.ndarray, cutoff: float, width: float
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """phi(r), phi'(r), phi''(r) of the cutoff taper: 1 up to r_0 = (1 - width) r_c, then
    1 - S(u), u = (r - r_0) / (width r_c), with the quintic step S = 10u^3 - 15u^4 + 6u^5, so
    phi is 0 at r_c with its first two derivatives at both ends (the energy, force and
    stiffness are continuous as a pair crosses r_c)."""
    span = width * cutoff
    u = np.clip((r - (cutoff - span)) / span, 0.0, 1.0)
    phi = 1.0 - u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
    dphi = -30.0 * u * u * (1.0 - u) ** 2 / span
    ddphi = -60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / span**2
    return phi, dphi, ddphi


def _kernel_hessian(d: np.ndarray, nu: np.ndarray, alpha: float,
                    tapered: tuple[float, float] | None = None) -> np.ndarray:
    """Hess_d K as (m, 3, 3) blocks (see :func:`_hessian_coefficients`)."""
    return _from_coefficients(np.stack(_hessian_coefficients(d, nu, alpha, tapered), axis=1),
                              d, nu)


def _from_coefficients(coef: np.ndarray, d: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """a nu nu^T + b (nu d^T + d nu^T) + c d d^T + e I as (m, 3, 3) blocks."""
    a, b, c, e = coef.T
    nd = nu[:, :, None] * d[:, None, :]
    return (a[:, None, None] * (nu[:, :, None] * nu[:, None, :])
            + b[:, None, None] * (nd + nd.transpose(0, 2, 1))
            + c[:, None, None] * (d[:, :, None] * d[:, None, :]) + e[:, None, None] * np.eye(3))


def _psd_hessian(coef: np.ndarray, d: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Positive semi-definite part of a nu nu^T + b (nu d^T + d nu^T) + c d d^T + e I, in closed
    form: the block acts on span{d, nu} as a 2x2 matrix and as e on the normal to that plane."""
    a, b, c, e = coef.T
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    u1 = d / r[:, None]
    g = np.einsum("ij,ij->i", nu, u1)
    w = nu - g[:, None] * u1
    dl = np.linalg.norm(w, axis=1)
    bad = dl < 1e-9  # nu parallel to d: any unit vector normal to d spans the plane
    if bad.any():
        trial = np.where(np.abs(u1[bad, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        w[bad] = np.cross(u1[bad], trial)
        dl[bad] = np.linalg.norm(w[bad], axis=1)
        g[bad] = np.sign(g[bad])
    u2 = w / dl[:, None]
    dl = np.sqrt(np.maximum(1.0 - g * g, 0.0))
    # coordinates in (u1, u2): nu = (g, dl), d = (r, 0)
    p = a * g * g + 2.0 * b * g * r + c * r * r + e
    q = a * g * dl + b * dl * r
    t = a * dl * dl + e
    mean, rad = 0.5 * (p + t), np.hypot(0.5 * (p - t), q)
    th = 0.5 * np.arctan2(2.0 * q, p - t)
    v1 = np.cos(th)[:, None] * u1 + np.sin(th)[:, None] * u2
    v2 = -np.sin(th)[:, None] * u1 + np.cos(th)[:, None] * u2
    u3 = np.cross(u1, u2)

    def outer(x: np.ndarray) -> np.ndarray:
        return x[:, :, None] * x[:, None, :]

    return (np.maximum(mean + rad, 0.0)[:, None, None] * outer(v1)
            + np.maximum(mean - rad, 0.0)[:, None, None] * outer(v2)
            + np.maximum(e, 0.0)[:, None, None] * outer(u3))


def _same_keys(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """The two point sets have the same keys in the same order."""
    return a is not None and b is not None and np.array_equal(a, b)


def _power(x: np.ndarray, a: float) -> np.ndarray:
    """x**a, by repeated multiplication for small integer exponents (much faster than pow)."""
    k = int(round(a))
    if k == a and 0 <= k <= 8:
        out = np.ones_like(x)
        base = x.copy()
        while k:
            if k & 1:
                out *= base
            k >>= 1
            if k:
                base *= base
        return out
    return np.power(x, a)


def _split(cells: np.ndarray, corners: np.ndarray, flag: np.ndarray):
    """Replace flagged subfaces by their four children (integer barycentric midpoints)."""
    keep_c, keep_k = cells[~flag], corners[~flag]
    fc, fk = cells[flag], corners[flag]
    a, b, c = fk[:, 0], fk[:, 1], fk[:, 2]
    ab, bc, ca = (a + b) // 2, (b + c) // 2, (c + a) // 2
    kids = np.stack([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
                     np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)], axis=1)
    return (np.concatenate([keep_c, np.repeat(fc, 4)]),
            np.concatenate([keep_k, kids.reshape(-1, 3, 3)]))


def _group(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group equal rows: (inverse index of each row, index of one row per group)."""
    if len(keys) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    order = np.lexsort(keys.T[::-1])
    sk = keys[order]
    new = np.ones(len(keys), dtype=bool)
    new[1:] = np.any(sk[1:] != sk[:-1], axis=1)
    gid = np.cumsum(new) - 1
    inv = np.empty(len(keys), dtype=np.int64)
    inv[order] = gid
    return inv, order[new]


def load_vector(node_grad: np.ndarray, node_of_dof: np.ndarray) -> np.ndarray:
    """The contact force -dE_c/dX as a nodal virtual-work vector in the velocity space layout."""
    return -node_grad[node_of_dof].ravel()
