"""Remeshing inside a run (PETSc's ``TSSetResize``): the shape of a step gets a new
connectivity (membrane_fem/remesh.py) and a new :class:`~membrane_fem.model.Membrane` is built
on it in memory; the run then solves that step again. With a run folder the checkpoint is
replaced by the remeshed one (the previous kept as ``checkpoint.pre_remesh.npz``) and
``meta.json`` records the remesh, so a resume continues on the new mesh.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path

import numpy as np

from membrane_fem import checkpoint
from membrane_fem.build import distribute_mesh
from membrane_fem.geometry import geometry_order
from membrane_fem.log import get_logger
from membrane_fem.model import Membrane
from membrane_fem.remesh import RemeshResult, remesh
from membrane_fem.state import RunFailure
from meshes.check import MeshError

log = get_logger()

#: A run stops after this many remeshes.
MAX_REMESHES = 1000
PRE_REMESH = "checkpoint.pre_remesh.npz"


def rebuild(run, snap) -> Membrane:
    """The membrane of ``snap``'s shape on a new mesh (``run``: the Integrator)."""
    comm, state, scene = run.comm, snap.state, run.scene
    at = (state.step, state.t)
    if run.state.counters.remeshes >= MAX_REMESHES:
        raise RunFailure(*at, f"{MAX_REMESHES} remeshes reached")
    order = geometry_order(run.model.mesh)
    result, err = None, None
    if comm.rank == 0:
        try:
            result = remesh(*snap.surface, h=state.remesh_h)
        except MeshError as e:
            err = str(e)
    err = comm.bcast(err, root=0)
    if err:
        raise RunFailure(*at, f"remeshing failed: {err}")
    summary = comm.bcast(None if result is None else dataclasses.replace(
        result, x=np.empty((0, 3)), cells=np.empty((0, 6), dtype=np.int64)), root=0)
    log.info("remesh %d at step %d: %d -> %d vertices (h = %.4g), min quality %.3f -> %.3f, "
             "%d straight edge(s), area %+.2e, volume %+.2e (relative), self-intersecting "
             "pairs %d -> %d", run.state.counters.remeshes + 1, state.step, summary.vertices_before,
             summary.vertices_after, summary.h, summary.quality_before, summary.quality_after,
             summary.straightened, summary.area_after / summary.area_before - 1.0,
             summary.volume_after / summary.volume_before - 1.0, summary.intersections_before,
             summary.intersections_after)
    if summary.quality_after <= scene["mesh.remesh_quality"]:
        raise RunFailure(state.step, float("nan"), f"remeshing reached min quality "
                                                   f"{summary.quality_after:.3g} only, not "
                                                   "above mesh.remesh_quality")
    folder = run.out if run.out is not None and scene["output.checkpoints"] else None
    if folder is not None and comm.rank == 0:
        _record(folder, result, state.step, state.t)
    try:
        mesh = distribute_mesh(comm, result.x if result else None,
                               result.cells if result else None, order)
        return Membrane(scene, mesh, counters=run.state.counters, area0=snap.area0,
                        volume0=snap.volume0)
    except MeshError as e:
        if folder is not None and comm.rank == 0:  # the state before the remesh stands
            os.replace(folder / PRE_REMESH, folder / checkpoint.NAME)
        comm.barrier()
        raise RunFailure(state.step, float("nan"), f"the remeshed shape was refused ({e}); "
                                                   "the checkpoint before the remesh is "
                                                   "restored") from e


def remesh_checkpoint(folder: str | Path, comm, *, h: float | None = None,
                      iterations: int = 10) -> RemeshResult:
    """Replace ``folder/checkpoint.npz`` by the same state on a remeshed shape (rank 0 works),
    as a run does at a remesh: the previous checkpoint is kept as ``PRE_REMESH``, the
    checkpoint's ``remeshes`` count goes up by one and ``meta.json`` records the remesh. Every
    rank returns the result, with the arrays on rank 0 only.

    Raises:
        MeshError: If the remeshed surface is not closed and outward oriented (nothing is
            replaced then).
    """
    folder = Path(folder)
    result, err = None, None
    if comm.rank == 0:
        try:
            with np.load(folder / checkpoint.NAME) as z:
                result = remesh(z["x"], z["cells"], h=h, iterations=iterations)
                step, t = int(z["step"]), float(z["t"])
            _record(folder, result, step, t)
        except MeshError as e:
            err = str(e)
    err = comm.bcast(err, root=0)
    if err:
        raise MeshError(f"remeshing failed: {err}")
    summary = comm.bcast(None if result is None else dataclasses.replace(
        result, x=np.empty((0, 3)), cells=np.empty((0, 6), dtype=np.int64)), root=0)
    return result if comm.rank == 0 else summary


def _record(folder: Path, result: RemeshResult, step: int, t: float) -> None:
    """The remeshed checkpoint in place of the step's one (kept as PRE_REMESH), and the
    remesh in ``meta.json`` (rank 0)."""
    with np.load(folder / checkpoint.NAME) as z:
        # the scheme's history is of the old nodes: the remeshed state starts afresh
        data = {k: z[k] for k in z.files if not k.startswith(checkpoint.HISTORY)}
    shutil.copyfile(folder / checkpoint.NAME, folder / PRE_REMESH)
    data["x"], data["cells"] = result.x, result.cells
    data["remeshes"] = np.asarray(int(data.get("remeshes", 0)) + 1)
    checkpoint.save(folder, data)
    meta_path = folder / "meta.json"
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    record = {k: v for k, v in dataclasses.asdict(result).items() if k not in ("x", "cells")}
    record.update(step=step, t=t)
    meta.setdefault("remeshes", []).append(record)
    tmp = folder / "meta.json.tmp"
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    os.replace(tmp, meta_path)
