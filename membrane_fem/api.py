"""The Python API: load a scene, run it (with your own monitors and stop conditions), get the
time series back, resume a run folder. Everything here is exported from ``membrane_fem``.

    import membrane_fem as mf

    result = mf.run("relax", {"mesh.vertices": 412, "time.t_end": 0.01})
    result.series["E_b"]        # numpy arrays by column
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from membrane_fem import scene as sc
from membrane_fem.monitors import Monitor
from membrane_fem.resume import load_resume
from membrane_fem.simulation import Simulation


@dataclasses.dataclass
class Result:
    """A finished (or interrupted) run.

    Attributes:
        rows: The time-series rows of this call, one dict per step.
        status: ``finished`` or ``interrupted`` (a failure raises RunFailure instead).
        folder: The run folder, if one was written.
        simulation: The :class:`~membrane_fem.simulation.Simulation` (its last mesh and state).
    """

    rows: list[dict[str, float]]
    status: str
    folder: Path | None
    simulation: Simulation

    @property
    def series(self) -> dict[str, np.ndarray]:
        """The rows as one numpy array per column."""
        keys = list(dict.fromkeys(k for r in self.rows for k in r))
        return {k: np.array([r.get(k, np.nan) for r in self.rows], dtype=float) for k in keys}


def load_scene(source: str | Path | dict, overrides: dict[str, Any] | None = None
               ) -> dict[str, Any]:
    """A validated scene: a shipped name (``relax``, ``growth``, ``collapse``), a TOML file or
    a dict (nested or flat ``"a.b"`` keys), with ``overrides`` by flat key."""
    return sc.load(source, overrides)


def run(scene: str | Path | dict, overrides: dict[str, Any] | None = None, *,
        out: str | Path | None = None, monitors: tuple[Monitor, ...] = (),
        events: tuple = (), progress: bool = False, overwrite: bool = False,
        comm: MPI.Comm = MPI.COMM_WORLD) -> Result:
    """Run a scene. ``out``: a run folder (new or empty; ``overwrite`` replaces a run folder).
    ``monitors`` (:class:`membrane_fem.monitors.Monitor`, e.g. ``Callback(fn)``) see every
    row and frame; ``events`` end the run early (:class:`membrane_fem.events.StopWhen`)."""
    resolved = scene if isinstance(scene, dict) and "gamma" in scene and "time.dt" in scene \
        else sc.load(scene, overrides)
    sim = Simulation(resolved, comm)
    rows = sim.run(out, progress=progress, overwrite=overwrite, monitors=monitors,
                   events=events)
    return Result(rows, sim.outcome.status, Path(out) if out is not None else None, sim)


def resume_run(folder: str | Path, overrides: dict[str, Any] | None = None, *,
               monitors: tuple[Monitor, ...] = (), events: tuple = (), progress: bool = False,
               comm: MPI.Comm = MPI.COMM_WORLD) -> Result | None:
    """Continue the run in ``folder`` from its checkpoint (``overrides``: the keys a resume
    may change, e.g. ``{"time.t_end": 1.0}``); None if there is nothing to do."""
    loaded = load_resume(folder, overrides, comm=comm)
    if loaded is None:
        return None
    scene, ck = loaded
    sim = Simulation(scene, comm, resume=ck)
    rows = sim.run(Path(folder), progress=progress, monitors=monitors, events=events)
    return Result(rows, sim.outcome.status, Path(folder), sim)
