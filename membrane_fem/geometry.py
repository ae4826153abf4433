"""The moving surface mesh: creation from rank-0 arrays, node maps, quality and inversion checks.

All numpy geometry here works on the dolfinx geometry array ``mesh.geometry.x`` (owned + ghost
nodes). Reductions over cells use owned cells only, combined with ``allreduce``.
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from membrane_fem import _backend

_backend.require_dolfinx()

import basix
import basix.ufl
from dolfinx import fem
from dolfinx import mesh as dmesh

from membrane_fem.intersect import self_intersections


def create_surface_mesh(comm: MPI.Comm, x: np.ndarray | None, cells: np.ndarray | None,
                        order: int) -> dmesh.Mesh:
    """Distribute a surface mesh given on rank 0 (other ranks pass ``None``).

    Args:
        comm: Communicator.
        x: Node coordinates on rank 0, shape (n, 3).
        cells: Cells on rank 0 in basix node order, shape (m, 3 * order).
        order: Geometry order (1 or 2).
    """
    if comm.rank != 0 or x is None:
        x = np.zeros((0, 3), dtype=np.float64)
        cells = np.zeros((0, 3 * order), dtype=np.int64)
    element = basix.ufl.element("Lagrange", "triangle", order, shape=(3,))
    partitioner = dmesh.create_cell_partitioner(dmesh.GhostMode.shared_facet, 2)
    return dmesh.create_mesh(comm, np.asarray(cells, dtype=np.int64), element,
                             np.asarray(x, dtype=np.float64), partitioner=partitioner)


def geometry_dofmap(mesh: dmesh.Mesh) -> np.ndarray:
    """Cell-to-geometry-node map (num_cells_local_with_ghosts, nodes_per_cell)."""
    dofmaps = getattr(mesh.geometry, "dofmaps", None)
    if dofmaps is None:
        return mesh.geometry.dofmap
    return dofmaps(0) if callable(dofmaps) else dofmaps[0]


def geometry_order(mesh: dmesh.Mesh) -> int:
    """Degree of the coordinate element (1: flat triangles, 2: curved 6-node triangles)."""
    cmaps = getattr(mesh.geometry, "cmaps", None)
    if cmaps is None:
        return mesh.geometry.cmap.degree
    return (cmaps(0) if callable(cmaps) else cmaps[0]).degree


def node_of_dof(V: fem.FunctionSpace) -> np.ndarray:
    """For a blocked Lagrange space with the coordinate element: geometry node of each dof block."""
    mesh = V.mesh
    im = V.dofmap.index_map
    out = np.full(im.size_local + im.num_ghosts, -1, dtype=np.int64)
    out[V.dofmap.list.ravel()] = geometry_dofmap(mesh).ravel()
    if np.any(out < 0):  # pragma: no cover - defensive
        raise RuntimeError("function space dofs do not match the geometry nodes")
    return out


def owned_cells(mesh: dmesh.Mesh) -> int:
    return mesh.topology.index_map(mesh.topology.dim).size_local


def cell_corners(mesh: dmesh.Mesh) -> np.ndarray:
    """Corner coordinates of the owned cells, shape (m, 3, 3)."""
    g = geometry_dofmap(mesh)[: owned_cells(mesh), :3]
    return mesh.geometry.x[g]


def triangle_quality(corners: np.ndarray) -> np.ndarray:
    """Shape quality q = 4 sqrt(3) A / (a^2 + b^2 + c^2) of flat triangles (1 = equilateral)."""
    a = corners[:, 1] - corners[:, 0]
    b = corners[:, 2] - corners[:, 1]
    c = corners[:, 0] - corners[:, 2]
    area = 0.5 * np.linalg.norm(np.cross(a, -c), axis=1)
    s = (a * a).sum(1) + (b * b).sum(1) + (c * c).sum(1)
    return 4.0 * np.sqrt(3.0) * area / np.maximum(s, 1e-300)


def min_quality(mesh: dmesh.Mesh) -> float:
    """Global minimum triangle quality of the corner triangles."""
    q = triangle_quality(cell_corners(mesh))
    local = float(q.min()) if len(q) else 1.0
    return mesh.comm.allreduce(local, op=MPI.MIN)


class InversionCheck:
    """Detects inverted (folded-over) elements of a P1 or P2 surface mesh.

    An element is inverted when the Jacobian normal J_1 x J_2 of the curved cell, evaluated at its
    corners, edge midpoints and centroid, points against the normal of its flat corner triangle, or
    when the flat triangle has collapsed (quality below ``min_quality``).
    """

    def __init__(self, mesh: dmesh.Mesh, min_quality: float = 1e-4) -> None:
        self.mesh = mesh
        self.min_quality = min_quality
        order = geometry_order(mesh)
        pts = np.array([[0, 0], [1, 0], [0, 1], [0.5, 0], [0.5, 0.5], [0, 0.5], [1 / 3, 1 / 3]])
        element = basix.create_element(basix.ElementFamily.P, basix.CellType.triangle, order,
                                       basix.LagrangeVariant.equispaced)
        tab = element.tabulate(1, pts)  # (3, npts, ndofs, 1)
        self.dphi = tab[1:, :, :, 0]  # (2, npts, ndofs)

    def count(self) -> int:
        """Global number of inverted elements."""
        mesh = self.mesh
        g = geometry_dofmap(mesh)[: owned_cells(mesh)]
        xc = mesh.geometry.x[g]  # (m, ndofs, 3)
        flat = np.cross(xc[:, 1] - xc[:, 0], xc[:, 2] - xc[:, 0])
        j1 = np.einsum("pd,mdk->mpk", self.dphi[0], xc)
        j2 = np.einsum("pd,mdk->mpk", self.dphi[1], xc)
        nrm = np.cross(j1, j2)
        bad = np.any(np.einsum("mpk,mk->mp", nrm, flat) <= 0.0, axis=1)
        bad |= triangle_quality(xc[:, :3]) < self.min_quality
        return mesh.comm.allreduce(int(bad.sum()), op=MPI.SUM)


def owned_vertex_positions(mesh: dmesh.Mesh) -> np.ndarray:
    """Coordinates of the owned mesh vertices (corner nodes), each vertex once across ranks."""
    tdim = mesh.topology.dim
    mesh.topology.create_connectivity(0, tdim)
    nv = mesh.topology.index_map(0).size_local
    nodes = dmesh.entities_to_geometry(mesh, 0, np.arange(nv, dtype=np.int32), False)
    return mesh.geometry.x[nodes.ravel()]


def mesh_quadrature_degree(order: int) -> int:
    """Default quadrature degree for geometry order 1 or 2 (P2 fields)."""
    return 4 if order == 1 else 6



def mean_edge_length(mesh: dmesh.Mesh) -> float:
    """Mean corner-to-corner edge length over the owned cells (each edge of a cell counted)."""
    xc = cell_corners(mesh)
    e = np.linalg.norm(xc - np.roll(xc, 1, axis=1), axis=2)
    total = mesh.comm.allreduce(float(e.sum()), op=MPI.SUM)
    count = mesh.comm.allreduce(int(e.size), op=MPI.SUM)
    return total / max(count, 1)


def equilateral_edge_length(area: float, nverts: int) -> float:
    """Edge length h of an equilateral triangulation of a closed surface with this area and
    vertex count: it has ~2N triangles of area sqrt(3) h^2 / 4 each."""
    return float(np.sqrt(2.0 * area / (np.sqrt(3.0) * nverts)))


def equilateral_edge(mesh: dmesh.Mesh) -> float:
    """:func:`equilateral_edge_length` for the mesh's corner area and vertex count."""
    xc = cell_corners(mesh)
    area = 0.5 * np.linalg.norm(np.cross(xc[:, 1] - xc[:, 0], xc[:, 2] - xc[:, 0]), axis=1)
    total = mesh.comm.allreduce(float(area.sum()), op=MPI.SUM)
    return equilateral_edge_length(total, mesh.topology.index_map(0).size_global)


def gather_surface(mesh: dmesh.Mesh) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
    """The whole surface on rank 0: node coordinates and cells in input (global) node numbering.

    Other ranks get ``(None, None)``. Node ids are ``geometry.input_global_indices`` and cells
    are in input order (``topology.original_cell_index``), so the result does not depend on the
    partition and ``create_surface_mesh`` rebuilds the same mesh from it.
    """
    comm = mesh.comm
    nc = owned_cells(mesh)
    g = geometry_dofmap(mesh)[:nc]
    gid = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
    original = np.asarray(mesh.topology.original_cell_index, dtype=np.int64)[:nc]
    parts = comm.gather((gid, mesh.geometry.x.copy(), gid[g], original), root=0)
    if comm.rank != 0:
        return None, None
    n = 1 + max(int(p[0].max(initial=-1)) for p in parts)
    x = np.zeros((n, 3))
    for ids, xs, _, _ in parts:
        x[ids] = xs
    m = sum(len(p[3]) for p in parts)
    cells = np.zeros((m, g.shape[1]), dtype=np.int64)
    for _, _, cs, orig in parts:  # input cell order: the mesh rebuilds exactly as it was
        cells[orig] = cs
    return x, cells


def gather_nodes(mesh: dmesh.Mesh, values: np.ndarray) -> np.ndarray | None:
    """A field on the geometry nodes (local, with ghosts; shape (nodes, k)) on rank 0 in input
    node numbering, as :func:`gather_surface` numbers the nodes; None on other ranks."""
    gid = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
    parts = mesh.comm.gather((gid, np.asarray(values)), root=0)
    if mesh.comm.rank != 0:
        return None
    n = 1 + max(int(p[0].max(initial=-1)) for p in parts)
    out = np.zeros((n, *np.shape(values)[1:]))
    for ids, vals in parts:
        out[ids] = vals
    return out


def local_nodes(mesh: dmesh.Mesh, values: np.ndarray) -> np.ndarray:
    """The local geometry nodes' rows (with ghosts) of a field in input node numbering."""
    return np.asarray(values)[np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)]


def count_self_intersections(mesh: dmesh.Mesh) -> int:
    """Global number of intersecting flat sub-triangle pairs of the surface mesh
    (:func:`membrane_fem.intersect.self_intersections` on the gathered surface)."""
    x, cells = gather_surface(mesh)
    n = len(self_intersections(x, cells)) if mesh.comm.rank == 0 else 0
    return mesh.comm.bcast(n, root=0)
