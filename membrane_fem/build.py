"""Building a run's mesh and contact model from a scene: the gmsh sphere or a mesh file with the
initial perturbation, distributed over the ranks; the cost announcement of large meshes; the
automatic contact parameters.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from mpi4py import MPI

from membrane_fem import _backend  # noqa: F401

# isort: split

import ufl
from dolfinx import fem

from forms.pressure import pressure_jump
from membrane_fem import contact as mcontact
from membrane_fem.geometry import create_surface_mesh
from membrane_fem.log import get_logger
from meshes import shapes
from meshes.check import MeshError
from meshes.io import read_msh
from meshes.sphere import sphere_arrays

log = get_logger()

def build_mesh(comm: MPI.Comm, scene: dict[str, Any]):
    """gmsh / file mesh and the initial shape on rank 0, distributed to all ranks."""
    x = cells = None
    err = None
    order = scene["mesh.order"]
    if not scene["mesh.file"] and scene["mesh.vertices"] >= LARGE_MESH:
        announce_large_mesh(comm, scene["mesh.vertices"], scene["solver.linear"])
    if comm.rank == 0:
        try:
            if scene["mesh.file"]:
                x, cells, order = read_msh(scene["mesh.file"])
            else:
                x, cells = sphere_arrays(scene["mesh.vertices"], order)
            kind = scene["initial.kind"]
            nverts = len(np.unique(cells[:, :3]))
            if kind == "mode":
                x = shapes.mode_perturbation(x, scene["initial.l"], scene["initial.m"],
                                             scene["initial.amplitude"])
            elif kind == "noise":
                lmax = scene["initial.lmax"] or shapes.resolution_lmax(nverts)
                x = shapes.noise_perturbation(x, lmax, scene["initial.amplitude"],
                                              scene["initial.seed"])
        except MeshError as e:
            err = str(e)
    err, order = comm.bcast((err, order), root=0)
    if err:
        raise MeshError(err)
    return distribute_mesh(comm, x, cells, order)


#: Meshes from this many vertices on log their cost before meshing (gmsh takes minutes there).
LARGE_MESH = 20_000
#: The measured cost of one fresh-LU step on one rank at 50 000 vertices
#: (docs/benchmarks/bench_scaling.json): seconds, peak GiB; time grows as n^1.44 (12 208 to
#: 50 000 vertices, same file), memory is scaled as the LU fill of a surface mesh, n log n.
STEP_COST_50K = (163.0, 15.7)



def step_cost(vertices: int) -> tuple[float, float]:
    """Estimated seconds and GiB (one rank, fresh LU) of one step on ``vertices`` vertices."""
    r = vertices / 50_000
    seconds = STEP_COST_50K[0] * r**1.44
    gib = STEP_COST_50K[1] * r * math.log(vertices) / math.log(50_000)
    return seconds, gib


def announce_large_mesh(comm: MPI.Comm, vertices: int, linear: str) -> None:
    """Log a large mesh's size and estimated cost per step, and warn if it may not fit."""
    seconds, gib = step_cost(vertices)
    notes = {"lagged": " (solver.linear = lagged: the factorisation is reused, most steps cost a "
                       "few solves)",
             "iterative": " (solver.linear = iterative factorises nothing; its cost: "
                          "docs/performance.md, \"Linear solvers\")"}
    log.info("meshing a sphere of %d vertices; estimated per step on one rank with a fresh "
             "LU: %.0f s and %.1f GiB%s", vertices, seconds, gib, notes.get(linear, ""))
    if linear == "iterative":
        return
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        return
    if gib > 0.8 * total:
        log.warning("the estimated %.1f GiB per rank exceed 80%% of this machine's %.1f GiB: "
                    "the factorisation may not fit in memory", gib, total)


def distribute_mesh(comm: MPI.Comm, x: np.ndarray | None, cells: np.ndarray | None,
                    order: int):
    """Distribute rank-0 arrays and check that dolfinx's cell normals point outward."""
    mesh = create_surface_mesh(comm, x, cells, order)
    # The cell normals dolfinx uses must be the outward ones we checked on rank 0.
    X, n = ufl.SpatialCoordinate(mesh), ufl.CellNormal(mesh)
    vol = comm.allreduce(fem.assemble_scalar(fem.form(ufl.dot(X, n) / 3 * ufl.dx(domain=mesh))))
    if not vol > 0:
        raise MeshError(f"cell normals point inward after distribution (volume {vol:.3g})")
    return mesh


#: Automatic contact cutoff in units of the rest gap (paper's mesh: 2.25 x 0.067 R = 0.15 R).
CUTOFF_PER_GAP = 2.25


def contact_params(scene: dict[str, Any], edge: float) -> mcontact.ContactParams:
    """Contact parameters of a scene; fills the automatic gap, xi and flag distance in place.

    Args:
        scene: The resolved scene (``contact.*`` keys); updated with the values used.
        edge: Mean edge length of the mesh (units R).
    """
    alpha, alpha_detect = 4.0, 3.0
    depth = scene["contact.depth"]
    if not scene["contact.gap"]:
        # twice the point spacing of one subdivision: deeper levels refine the quadrature of
        # the same contact law (docs/formulation.md, "Two flat sheets and the choice of xi")
        gap = 2.0 * edge / 2 ** min(depth, 1)
        if scene["contact.cutoff"] and gap > scene["contact.cutoff"] / 2:
            raise ValueError(
                f"the mesh is too coarse for contact.cutoff = {scene['contact.cutoff']} at "
                f"contact.depth = {depth}: the automatic gap (two subdivided point spacings, "
                f"{gap:.3g}) exceeds half the cutoff; raise contact.depth or contact.cutoff "
                "(0: automatic), or set contact.gap")
        scene["contact.gap"] = gap
    if not scene["contact.cutoff"]:
        # the truncation follows the contact length scale: the pair count per point stays
        # bounded under refinement (cost ~ N log N); 2.25 gap = the paper's 0.15 R on its mesh
        scene["contact.cutoff"] = CUTOFF_PER_GAP * scene["contact.gap"]
    if not scene["contact.flag_distance"]:
        scene["contact.flag_distance"] = 2.0 * edge
    if not scene["contact.xi"]:
        scene["contact.xi"] = mcontact.xi_for_gap(pressure_jump(scene["gamma"]), alpha,
                                                  scene["contact.gap"])
    xi = scene["contact.xi"]
    return mcontact.ContactParams(
        xi=xi, cutoff=scene["contact.cutoff"], alpha=alpha, alpha_detect=alpha_detect,
        depth=depth, taper=scene["contact.taper"],
        flag_pressure=mcontact.flat_sheet_pressure(xi, alpha_detect,
                                                   scene["contact.flag_distance"]))
