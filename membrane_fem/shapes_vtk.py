"""The shape series of a run: ``shapes/NNNN.vtu`` per written frame, listed in ``shapes.pvd``.

A frame is the whole surface as VTK quadratic triangles (cell type 22) with the point data
``velocity``, ``curvature_vector`` (3-vectors) and ``tension`` (scalar), gathered to rank 0 in
input node numbering (:func:`membrane_fem.geometry.gather_surface`): the file does not depend on
the partition and its points are ``frames/NNNN.npz``'s ``x``. NNNN is the frame index of
``frames.csv``. ``shapes.pvd`` (a ParaView collection; VTK's and ParaView's PVD reader) lists
every frame with its time and is replaced atomically after each one, so a run is one time series
across resumes and remeshes.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from membrane_fem import _backend  # noqa: F401

# isort: split

from dolfinx import fem
from dolfinx import mesh as dmesh

from membrane_fem.geometry import gather_surface, node_of_dof
from membrane_fem.output import shapes_file

if TYPE_CHECKING:
    from membrane_fem.solver import MembraneSolver

#: The collection file of the series, in the run folder.
PVD = "shapes.pvd"
#: VTK_QUADRATIC_TRIANGLE.
VTK_QUADRATIC_TRIANGLE = 22
#: Node i of a VTK quadratic triangle is node ``VTK_FROM_BASIX[i]`` of the basix P2 triangle
#: (basix: corners, then the midpoints of edges 12, 02, 01; VTK: corners, then 01, 12, 20;
#: the inverse of ``dolfinx.cpp.io.perm_vtk(triangle, 6)``).
VTK_FROM_BASIX = np.array([0, 1, 2, 5, 3, 4])
_FRAME = re.compile(r"^shapes/(\d+)\.vtu$")


def gather_nodal(mesh: dmesh.Mesh, values: np.ndarray) -> np.ndarray | None:
    """Values at the local geometry nodes (n_local, k), on rank 0 in input node numbering
    (the numbering of :func:`membrane_fem.geometry.gather_surface`); ``None`` on other ranks.
    A node shared by ranks must have the same value on each (ghosts scattered forward)."""
    gid = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
    parts = mesh.comm.gather((gid, values), root=0)
    if mesh.comm.rank != 0:
        return None
    n = 1 + max(int(p[0].max(initial=-1)) for p in parts)
    out = np.zeros((n, values.shape[1]))
    for ids, vals in parts:
        out[ids] = vals
    return out


def read_pvd(path: Path) -> list[tuple[int, float]]:
    """The (frame, time) entries of a series' ``shapes.pvd``, by frame; [] if there is none."""
    if not path.is_file():
        return []
    entries = []
    for ds in ET.parse(path).getroot().iter("DataSet"):
        m = _FRAME.match(ds.get("file", ""))
        if m:
            entries.append((int(m.group(1)), float(ds.get("timestep"))))
    return sorted(entries)


def write_pvd(path: Path, entries: list[tuple[int, float]]) -> None:
    """``shapes.pvd`` listing ``entries`` (frame, time), replaced atomically."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    lines += [f'    <DataSet timestep="{t!r}" group="" part="0" file="{shapes_file(k)}"/>'
              for k, t in entries]
    lines += ["  </Collection>", "</VTKFile>", ""]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines))
    os.replace(tmp, path)


class ShapeSeries:
    """Writer of the shape series of a run folder.

    Args:
        solver: The membrane solver (mesh, velocity ``v``, tension ``lam``, curvature ``kappa``).
        folder: The run folder.
        keep: Frames already written and kept (0 for a new run; ``RunOutput.nframes`` on a
            resume): ``shapes.pvd`` is rebuilt with frames 0..keep-1 and files of later frames
            are deleted (they are written again).
    """

    def __init__(self, solver: MembraneSolver, *, folder: Path, keep: int) -> None:
        self.solver = solver
        self.folder = Path(folder)
        mesh = solver.mesh
        self.velocity = fem.Function(solver.V)
        self.curvature = fem.Function(solver.V)
        self.tension = fem.Function(fem.functionspace(mesh, ("Lagrange", 2)))
        self.vector_node = node_of_dof(solver.V)  # geometry node of each dof (block)
        self.scalar_node = node_of_dof(self.tension.function_space)
        self.entries: list[tuple[int, float]] = []
        if mesh.comm.rank == 0:
            (self.folder / "shapes").mkdir(exist_ok=True)
            self.entries = [(k, t) for k, t in read_pvd(self.folder / PVD)
                            if k < keep and (self.folder / shapes_file(k)).is_file()]
            for path in (self.folder / "shapes").glob("*.vtu"):
                if not path.stem.isdigit() or int(path.stem) >= keep:
                    path.unlink()
            write_pvd(self.folder / PVD, self.entries)

    def _nodal(self) -> np.ndarray:
        """velocity, curvature_vector, tension at the local geometry nodes, (n_local, 7)."""
        s = self.solver
        self.velocity.x.array[:] = s.v.x.array
        self.curvature.interpolate(s.kappa)
        self.tension.interpolate(s.lam)
        nx = s.mesh.geometry.x.shape[0]
        out = np.zeros((nx, 7))
        for f, node, cols in ((self.velocity, self.vector_node, slice(0, 3)),
                              (self.curvature, self.vector_node, slice(3, 6)),
                              (self.tension, self.scalar_node, slice(6, 7))):
            f.x.scatter_forward()
            out[node, cols] = f.x.array.reshape(len(node), -1)
        return out

    def write(self, *, frame: int, t: float, surface: tuple | None = None) -> None:
        """Write frame ``frame`` (time ``t``) and list it in ``shapes.pvd`` (collective).
        ``surface``: the frame's ``gather_surface`` result if the caller has it (on every
        rank), gathered here otherwise."""
        mesh = self.solver.mesh
        x, cells = surface if surface is not None else gather_surface(mesh)
        values = gather_nodal(mesh, self._nodal())
        if mesh.comm.rank != 0:
            return
        import pyvista as pv

        grid = pv.UnstructuredGrid({VTK_QUADRATIC_TRIANGLE: cells[:, VTK_FROM_BASIX]}, x)
        grid.point_data["velocity"] = values[:, 0:3]
        grid.point_data["curvature_vector"] = values[:, 3:6]
        grid.point_data["tension"] = values[:, 6]
        grid.field_data["TimeValue"] = np.array([float(t)])
        grid.save(self.folder / shapes_file(frame))
        self.entries = [e for e in self.entries if e[0] < frame] + [(frame, float(t))]
        write_pvd(self.folder / PVD, self.entries)
