"""Checkpoints: the whole state of a run in one partition-independent file, written atomically.

The state at step n is the node positions X^n (all P2 geometry nodes, in input numbering, with
the cells), t^n, the trial step of step n, the bookkeeping of the output folder (rows and frames
written, the initial area) and what the time scheme keeps of earlier steps (the ``history_``
arrays of the bdf2 scheme: node fields in the same numbering; none after a remesh). Rank 0
gathers it and writes ``checkpoint.npz`` through a temporary file and ``os.replace``, so a run
killed at any moment leaves either the previous checkpoint or the new one, never a torn file. A
resume may use any number of ranks: the mesh is rebuilt from the stored arrays and distributed
anew.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from membrane_fem.geometry import gather_surface

NAME = "checkpoint.npz"
#: The prefix of the time scheme's history arrays (node fields in input numbering).
HISTORY = "history_"


class CheckpointError(RuntimeError):
    """A missing, unreadable or mismatched checkpoint."""


def write(folder: Path, mesh, state: dict[str, Any],
          surface: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Write ``folder/checkpoint.npz`` atomically (rank 0).

    Args:
        surface: The shape as ``gather_surface(mesh)`` returned it, if the caller has it already;
            gathered here otherwise.
    """
    x, cells = surface if surface is not None else gather_surface(mesh)
    if mesh.comm.rank != 0:
        return
    save(folder, {"x": x, "cells": cells, **state})


def save(folder: Path, data: dict[str, Any]) -> None:
    """``folder/checkpoint.npz`` from its arrays, through a temporary file, ``fsync`` and
    ``os.replace`` (the caller is rank 0)."""
    tmp = Path(folder) / (NAME + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **{k: np.asarray(v) for k, v in data.items()})
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, Path(folder) / NAME)


def read(folder: Path, comm: MPI.Comm) -> dict[str, Any]:
    """Load ``folder/checkpoint.npz`` on rank 0 and broadcast it (arrays only on rank 0)."""
    data, err = None, None
    if comm.rank == 0:
        path = Path(folder) / NAME
        try:
            with np.load(path) as z:
                data = {k: z[k] for k in z.files}
        except FileNotFoundError:
            err = f"no {NAME} in {folder}: nothing to resume (was output.checkpoint_every 0?)"
        except Exception as e:  # a torn or foreign file
            err = (f"{path} is not a readable checkpoint ({type(e).__name__}): torn, or not "
                   "written by membrane-fem")
    err = comm.bcast(err, root=0)
    if err:
        raise CheckpointError(err)
    scalars = comm.bcast({k: v.item() for k, v in data.items() if v.ndim == 0}
                         if comm.rank == 0 else None, root=0)
    if comm.rank == 0:
        scalars["x"], scalars["cells"] = data["x"], data["cells"]
    else:
        scalars["x"] = scalars["cells"] = None
    # the scheme's history fields (membrane_fem/schemes.py), on every rank
    history = comm.bcast({k: v for k, v in data.items() if k.startswith(HISTORY) and v.ndim}
                         if comm.rank == 0 else None, root=0)
    scalars.update(history)
    return scalars
