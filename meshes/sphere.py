"""Unit-sphere surface meshes from gmsh, selected by target vertex count.

gmsh runs on one process only (the caller's rank 0); the arrays returned here are handed to
:func:`membrane_fem.geometry.create_surface_mesh`, which distributes them. Lengths are in units of
the rest radius R = 1.
"""

from __future__ import annotations

import math

import numpy as np

from meshes.check import MeshError, check_closed_oriented, signed_volume

#: Named vertex-count presets (the paper uses 3230 for long runs, 12208 for growth rates).
PRESETS: dict[str, int] = {"tiny": 412, "coarse": 800, "paper": 3230, "fine": 12208}

#: gmsh 6-node triangle (vertices, then edges 01, 12, 20) -> basix P2 triangle order
#: (vertices, then edges opposite vertex 0, 1, 2 = 12, 20, 01).
_GMSH_TO_BASIX_P2 = np.array([0, 1, 2, 4, 5, 3])

#: Relative tolerance on the vertex count of a generated mesh.
VERTEX_TOLERANCE = 0.03


def _gmsh_sphere(h: float, order: int) -> tuple[np.ndarray, np.ndarray, int]:
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add("sphere")
        gmsh.model.occ.addSphere(0.0, 0.0, 0.0, 1.0)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMin", h)
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        gmsh.option.setNumber("Mesh.RandomSeed", 1.0)
        gmsh.model.mesh.generate(2)
        if order == 2:
            gmsh.model.mesh.setOrder(2)  # edge nodes are placed on the exact sphere (OCC)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        etype = 9 if order == 2 else 2
        _, elem_nodes = gmsh.model.mesh.getElementsByType(etype)
    finally:
        gmsh.finalize()
    x, cells = compact_gmsh(tags, coords, elem_nodes, 3 * order)
    # Snap every node radially onto the exact unit sphere.
    x /= np.linalg.norm(x, axis=1)[:, None]
    nverts = len(np.unique(cells[:, :3]))
    return x, cells, nverts


def compact_gmsh(tags: np.ndarray, coords: np.ndarray, elem_nodes: np.ndarray,
                 nodes_per_cell: int) -> tuple[np.ndarray, np.ndarray]:
    """gmsh node tags and element node lists -> (x, cells) using only the nodes cells use.

    gmsh also keeps nodes that no triangle uses (e.g. geometry points of a seam); they are dropped.
    """
    x = coords.reshape(-1, 3)
    index = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    index[tags.astype(np.int64)] = np.arange(len(tags))
    cells = index[elem_nodes.astype(np.int64)].reshape(-1, nodes_per_cell)
    used = np.unique(cells)
    remap = -np.ones(len(x), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return x[used], remap[cells]


def _size_for(nverts: int) -> float:
    # An equilateral triangulation of area 4*pi with edge h has ~ 8*pi/(sqrt(3) h^2) vertices.
    return math.sqrt(8.0 * math.pi / (math.sqrt(3.0) * nverts))


def sphere_arrays(vertices: int, order: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Mesh the unit sphere with about ``vertices`` vertices (within 3%).

    Args:
        vertices: Target number of mesh vertices (corner nodes), >= 50.
        order: Geometry order, 1 (flat triangles) or 2 (6-node triangles on the sphere).

    Returns:
        ``(x, cells)``: node coordinates (n, 3) and cells (m, 3 or 6) in basix node order,
        outward oriented, vertices (corner nodes) numbered first.

    Raises:
        MeshError: If the count cannot be met or the mesh fails its checks.
    """
    if order not in (1, 2):
        raise MeshError(f"mesh.order must be 1 or 2, got {order}")
    if vertices < 50:
        raise MeshError(f"mesh.vertices must be >= 50, got {vertices}")
    h = _size_for(vertices)
    best = None
    for _ in range(12):
        x, cells, n = _gmsh_sphere(h, order)
        err = n / vertices - 1.0
        if best is None or abs(err) < abs(best[2]):
            best = (x, cells, err)
        if abs(err) <= 0.5 * VERTEX_TOLERANCE:
            break
        h *= math.sqrt(n / vertices) ** (0.9)
    assert best is not None
    x, cells, err = best
    if abs(err) > VERTEX_TOLERANCE:
        raise MeshError(f"could not mesh the sphere with {vertices} vertices (off by {err:+.1%})")
    if order == 2:
        cells = cells[:, _GMSH_TO_BASIX_P2]
    return orient_and_check(x, cells)


def orient_and_check(x: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Renumber so corner nodes come first, make a star-shaped closed mesh point outward, check it.

    Only a *globally* inverted mesh is repaired (all faces flipped); a mesh whose faces disagree
    with each other is refused by :func:`meshes.check.check_closed_oriented`.
    """
    corners = np.unique(cells[:, :3])
    others = np.setdiff1d(np.arange(len(x)), corners)
    perm = np.concatenate([corners, others])
    inv = np.empty(len(x), dtype=np.int64)
    inv[perm] = np.arange(len(x))
    x, cells = x[perm], inv[cells]
    if signed_volume(x, cells[:, :3]) < 0:
        flip = [0, 2, 1] if cells.shape[1] == 3 else [0, 2, 1, 3, 5, 4]
        # P2 basix order: edge 3 is opposite vertex 0 (12), 4 opposite 1 (20), 5 opposite 2 (01);
        # swapping vertices 1 and 2 swaps edges 4 and 5.
        cells = cells[:, flip]
    check_closed_oriented(x[: len(corners)], cells[:, :3])
    return np.ascontiguousarray(x), np.ascontiguousarray(cells)
