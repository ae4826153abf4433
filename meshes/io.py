"""Reading user surface meshes (gmsh .msh with 3- or 6-node triangles)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from meshes.check import MeshError
from meshes.sphere import _GMSH_TO_BASIX_P2, compact_gmsh, orient_and_check


def read_msh(path: str | Path) -> tuple[np.ndarray, np.ndarray, int]:
    """Read a closed triangulated surface from a gmsh file.

    Returns:
        ``(x, cells, order)`` with cells in basix node order, checked closed, manifold and
        consistently oriented (a globally inward mesh is flipped outward).

    Raises:
        MeshError: Missing file, no triangles, or a surface that fails the checks.
    """
    import gmsh

    path = Path(path)
    if not path.is_file():
        raise MeshError(f"mesh file {path} does not exist")
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        try:
            gmsh.open(str(path))
        except Exception as e:  # gmsh raises a bare Exception
            raise MeshError(f"gmsh cannot read {path}: {e}") from e
        tags, coords, _ = gmsh.model.mesh.getNodes()
        found = {}
        for etype, order in ((2, 1), (9, 2)):
            _, nodes = gmsh.model.mesh.getElementsByType(etype)
            if len(nodes):
                found[order] = nodes
    finally:
        gmsh.finalize()
    if len(found) != 1:
        raise MeshError(f"{path}: expected one kind of triangle (3- or 6-node), found "
                        f"{sorted(found) or 'none'}")
    order, nodes = next(iter(found.items()))
    x, cells = compact_gmsh(tags, coords, nodes, 3 * order)
    if order == 2:
        cells = cells[:, _GMSH_TO_BASIX_P2]
    x, cells = orient_and_check(x, cells)
    return x, cells, order


def write_msh(path: str | Path, x: np.ndarray, tris: np.ndarray) -> None:
    """Write a flat (3-node) triangulation as a gmsh MSH 4.1 file (for tests and tools)."""
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("surface")
        s = gmsh.model.addDiscreteEntity(2)
        gmsh.model.mesh.addNodes(2, s, np.arange(1, len(x) + 1), np.asarray(x).ravel())
        gmsh.model.mesh.addElementsByType(s, 2, np.arange(1, len(tris) + 1),
                                          (np.asarray(tris) + 1).ravel())
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
