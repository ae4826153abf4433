"""Tangential mesh redistribution (ALE) for the P2 surface mesh.

In this model the state is the shape alone (the tension is a Lagrange multiplier and the
curvature is recomputed from X every step), so the mesh may move with the fluid velocity plus any
tangential velocity without changing the physics. The Lagrangian update X + dt v shears the mesh
with the surface flow; after it, :class:`TangentialRedistribution` moves every geometry node a
little within its tangent plane (docs/formulation.md, "Tangential redistribution"):

* a vertex node i moves by  d_i = omega P_i (xbar_i - x_i),  where xbar_i is the mean over the
  cells around i of the apex that would make that cell's corner triangle equilateral on its
  edge opposite i (angle-based smoothing: it drives the shape quality, not the size, since the
  incompressible flow already preserves element areas), and P_i = I - n_i n_i^T projects onto
  the tangent plane at the node (n_i: mean of the unit P2 Jacobian normals of the cells at i);
* an edge node m moves by  d_m = P_m (c_m - x_m),  where c_m is the midpoint of the chord
  between its (moved) end vertices: the P2 node goes back to the middle of its edge, which
  removes the parametric distortion the flow leaves inside curved cells.

Each displacement is tangential, so the shape changes only at second order: by
|d|^2 kappa_n / 2 normal to the surface per step. ``omega`` is a fraction per step; the step
limiter bounds the shear per step, so a fixed fraction keeps up with the flow at any speed.
All sums over cells are made on owned cells and completed over ranks with the geometry index
map, so every rank moves its owned and ghost nodes identically.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from mpi4py import MPI

from membrane_fem import _backend  # noqa: F401

# isort: split

import basix
from dolfinx import la

from membrane_fem.geometry import geometry_dofmap, geometry_order, owned_cells
from membrane_fem.remesh import EDGE_ENDS as _EDGE_ENDS
from membrane_fem.remesh import P2_NODES as _P2_NODES
from membrane_fem.remesh import p2_basis as _p2_basis


@dataclasses.dataclass(frozen=True)
class RedistributionResult:
    """What one redistribution pass did (global values, units R)."""

    max_move: float  # largest node displacement
    mean_move: float  # mean over all nodes


class TangentialRedistribution:
    """Tangential smoothing of a P2 surface mesh, applied after each Lagrangian update.

    Args:
        mesh: The moving P2 surface mesh (its geometry is changed in place).
        strength: Fraction ``omega`` in (0, 1] of the vertex correction applied per pass.
    """

    def __init__(self, mesh, strength: float = 0.2) -> None:
        if geometry_order(mesh) != 2:
            raise ValueError("tangential redistribution needs a P2 geometry (mesh.order = 2)")
        if not 0.0 < strength <= 1.0:
            raise ValueError(f"mesh.redistribute_strength must be in (0, 1], got {strength}")
        self.mesh = mesh
        self.comm: MPI.Comm = mesh.comm
        self.omega = float(strength)
        self.dofmap = np.asarray(geometry_dofmap(mesh))[: owned_cells(mesh)]
        element = basix.create_element(basix.ElementFamily.P, basix.CellType.triangle, 2,
                                       basix.LagrangeVariant.equispaced)
        self.dphi = element.tabulate(1, _P2_NODES)[1:, :, :, 0]  # (2, node, dof)
        self.imap = mesh.geometry.index_map()
        self.nn = self.imap.size_local + self.imap.num_ghosts
        self._vec = la.vector(self.imap, 4)
        corners = np.unique(self.dofmap[:, :3])
        self.is_vertex = np.zeros(self.nn, dtype=bool)
        self.is_vertex[corners] = True
        # ghost vertices of this rank may belong to cells it does not hold: complete the flag
        flag = la.vector(self.imap, 1)
        flag.array[:] = self.is_vertex
        flag.scatter_reverse(la.InsertMode.add)
        flag.scatter_forward()
        self.is_vertex = flag.array > 0

    def _accumulate(self, nodes: np.ndarray, values: np.ndarray,
                    weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Mean over cells of per-(cell, local node) values, per geometry node, completed over
        ranks with the geometry index map. ``weights`` (0/1 per entry) selects the entries that
        count. Returns (mean (n, 3), count (n,)); the mean is 0 where the count is 0."""
        flat = nodes.ravel()
        w = np.ones(flat.shape) if weights is None else weights.ravel().astype(float)
        sums = np.stack([np.bincount(flat, values[..., k].ravel() * w, minlength=self.nn)
                         for k in range(3)], axis=1)
        counts = np.bincount(flat, w, minlength=self.nn)
        vec = self._vec
        vec.array[:] = np.concatenate([sums, counts[:, None]], axis=1).ravel()
        vec.scatter_reverse(la.InsertMode.add)
        vec.scatter_forward()
        a = vec.array.reshape(-1, 4)
        return a[:, :3] / np.maximum(a[:, 3:], 1e-300), a[:, 3].copy()

    def normals(self) -> np.ndarray:
        """Unit normal at every geometry node: mean of the cells' unit P2 Jacobian normals."""
        xc = self.mesh.geometry.x[self.dofmap]  # (m, 6, 3)
        j1 = np.einsum("pd,mdk->mpk", self.dphi[0], xc)
        j2 = np.einsum("pd,mdk->mpk", self.dphi[1], xc)
        nrm = np.cross(j1, j2)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=2, keepdims=True), 1e-300)
        n, _ = self._accumulate(self.dofmap, nrm)
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    def vertex_targets(self) -> np.ndarray:
        """Mean equilateral apex over the cells around each vertex node (rows of non-vertices
        are meaningless)."""
        xc = self.mesh.geometry.x[self.dofmap[:, :3]]  # (m, 3, 3)
        nf = np.cross(xc[:, 1] - xc[:, 0], xc[:, 2] - xc[:, 0])
        nf /= np.maximum(np.linalg.norm(nf, axis=1, keepdims=True), 1e-300)
        apex = np.empty_like(xc)
        for c in range(3):
            a, b = xc[:, (c + 1) % 3], xc[:, (c + 2) % 3]
            e = b - a
            # in the cell's plane, perpendicular to the opposite edge, toward corner c
            apex[:, c] = 0.5 * (a + b) + (np.sqrt(3.0) / 2.0) * np.cross(nf, e)
        return self._accumulate(self.dofmap[:, :3], apex)[0]

    def _on_old_surface(self, disp: np.ndarray) -> np.ndarray:
        """New node positions: each node moved by the tangential ``disp`` *along the current
        P2 surface* (not its tangent plane), so the pass changes the shape only by
        re-interpolation.

        For every owned cell and local node k, the reference offset (a, b) with
        J_k (a, b) = disp_k is solved in least squares (J_k: the 3x2 P2 Jacobian at node k);
        where the offset stays inside the cell, the cell's P2 map is evaluated there. The mean
        over the cells that contain the offset point is taken (normally one; two on an edge).
        A node whose offset leaves every cell of its star keeps the tangent-plane position.
        """
        x = self.mesh.geometry.x
        xc = x[self.dofmap]  # (m, 6, 3)
        d = disp[self.dofmap]  # (m, 6, 3)
        j1 = np.einsum("pd,mdk->mpk", self.dphi[0], xc)  # d/dr at each local node
        j2 = np.einsum("pd,mdk->mpk", self.dphi[1], xc)  # d/ds
        g11 = np.sum(j1 * j1, axis=2)
        g12 = np.sum(j1 * j2, axis=2)
        g22 = np.sum(j2 * j2, axis=2)
        r1, r2 = np.sum(j1 * d, axis=2), np.sum(j2 * d, axis=2)
        det = np.maximum(g11 * g22 - g12 * g12, 1e-300)
        da, db = (g22 * r1 - g12 * r2) / det, (g11 * r2 - g12 * r1) / det
        r = _P2_NODES[None, :, 0] + da
        s = _P2_NODES[None, :, 1] + db
        tol = 1e-10
        inside = (r >= -tol) & (s >= -tol) & (r + s <= 1.0 + tol)
        y = np.einsum("mpd,mdk->mpk", _p2_basis(r, s), xc)  # (m, 6, 3)
        mean, count = self._accumulate(self.dofmap, y, weights=inside)
        found = count > 0
        out = x + disp  # fallback: the tangent plane
        out[found] = mean[found]
        moved = np.any(disp != 0.0, axis=1)
        out[~moved] = x[~moved]
        return out

    def _to_midpoints(self, xv: np.ndarray) -> np.ndarray:
        """Each edge node at the mean over its cells of its edge's chord midpoint in ``xv``."""
        mids = 0.5 * (xv[self.dofmap[:, _EDGE_ENDS[:, 0]]] + xv[self.dofmap[:, _EDGE_ENDS[:, 1]]])
        return self._accumulate(self.dofmap[:, 3:], mids)[0]

    def apply(self, fraction: float = 1.0) -> RedistributionResult:
        """One redistribution pass on the current geometry (in place).

        Args:
            fraction: Scales the whole pass, the vertex correction ``omega * d`` and the edge
                nodes' way back to their chord midpoints (in (0, 1]; the run's
                error-controlled steps pass the step's node displacement over
                ``time.max_move``, :meth:`Simulation.redistribute`).
        """
        x = self.mesh.geometry.x
        n = self.normals()
        d = self.vertex_targets() - x
        d -= np.sum(d * n, axis=1, keepdims=True) * n
        d[~self.is_vertex] = 0.0
        d *= self.omega * fraction
        # edge nodes: to the middle of the chord of their moved end vertices; a partial pass
        # (fraction < 1) follows the ends' moves but takes only that fraction of the node's own
        # way back from its offset to the chord midpoint
        e = self._to_midpoints(x + d) - x
        if fraction < 1.0:
            e -= (1.0 - fraction) * (self._to_midpoints(x) - x)
        e -= np.sum(e * n, axis=1, keepdims=True) * n
        e[self.is_vertex] = 0.0
        x_new = self._on_old_surface(d + e)
        move = np.linalg.norm(x_new - x, axis=1)[: self.imap.size_local]
        x[:] = x_new
        comm = self.comm
        total = comm.allreduce(float(move.sum()), op=MPI.SUM)
        count = comm.allreduce(len(move), op=MPI.SUM)
        return RedistributionResult(
            max_move=comm.allreduce(float(move.max(initial=0.0)), op=MPI.MAX),
            mean_move=total / max(count, 1))
