"""A scene ready to run: :class:`Simulation` puts the parts together (the membrane, its state,
the scheme, the step controller, the events and the monitors) and runs the time loop of
:mod:`membrane_fem.integrator`.

    sim = Simulation(scene.load("growth", {"time.t_end": 0.01}))
    rows = sim.run("results/growth")           # the time series; sim.outcome says how it ended

A resume is ``Simulation(scene, resume=checkpoint.read(folder, comm))``, on any number of
ranks; remeshing (``mesh.remesh_quality``) happens inside :meth:`Simulation.run`, in memory.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from membrane_fem import _backend  # noqa: F401

# isort: split

from membrane_fem import analysis, checkpoint
from membrane_fem import scene as sc
from membrane_fem.build import build_mesh, contact_params, distribute_mesh
from membrane_fem.controller import StepController
from membrane_fem.events import STOP_REQUESTED, Events, request_stop
from membrane_fem.geometry import equilateral_edge
from membrane_fem.integrator import Integrator
from membrane_fem.log import get_logger
from membrane_fem.model import ENERGY_ROUNDOFF, Membrane
from membrane_fem.monitors import Monitor, Outcome, Progress, Rows, folder_monitors
from membrane_fem.output import prepare_folder
from membrane_fem.schemes import Solves, make_scheme
from membrane_fem.state import RunFailure, State

log = get_logger()

__all__ = ["ENERGY_ROUNDOFF", "STOP_REQUESTED", "RunFailure", "Simulation", "build_mesh",
           "contact_params", "from_checkpoint", "request_stop"]


class Simulation:
    """One scene, from its initial shape or from a checkpoint (``resume``).

    Attributes:
        model: The :class:`~membrane_fem.model.Membrane` (after a run: on its last mesh).
        state: The :class:`~membrane_fem.state.State` (after a run: its last step).
        scheme, controller: The time scheme and the step controller of the scene.
        outcome: How the last :meth:`run` ended (``finished``, ``interrupted``).
    """

    def __init__(self, scene: dict[str, Any], comm: MPI.Comm = MPI.COMM_WORLD,
                 resume: dict[str, Any] | None = None) -> None:
        self.scene, self.comm, self.resume = scene, comm, resume
        if resume is None:
            mesh = build_mesh(comm, scene)
            self.state = State(dt=float(scene["time.dt"]))
        else:  # the shape of the checkpoint, on any number of ranks
            mesh = distribute_mesh(comm, resume["x"], resume["cells"], int(resume["order"]))
            self.state = State.from_checkpoint(resume)
        area0 = float(resume["area0"]) if resume is not None else None
        volume0 = None  # NaN (or absent): the run has no solute
        if resume is not None and np.isfinite(float(resume.get("volume0", np.nan))):
            volume0 = float(resume["volume0"])
        self.model = Membrane(scene, mesh, counters=self.state.counters, area0=area0,
                              volume0=volume0)
        # the remesh target is fixed once, from the mesh the run started with
        self.state.remesh_h = (float(scene["mesh.remesh_edge"]) or self.state.remesh_h
                               or equilateral_edge(mesh))
        self.scheme = make_scheme(scene["time.scheme"], self.state.counters)
        self.controller = StepController(scene, self.state.counters)
        if resume is not None:
            self.scheme.restore(self.model, resume)
            self.state.dt = self.controller.start_dt(self.state.dt)
            log.info("resuming at step %d, t = %.6g (resume %d)", self.state.step,
                     self.state.t, self.state.resumes)
        self.outcome: Outcome | None = None

    # the membrane's and the state's quantities a caller reads
    mesh = property(lambda self: self.model.mesh)
    solver = property(lambda self: self.model.solver)
    contact = property(lambda self: self.model.contact)
    dt = property(lambda self: float(self.scene["time.dt"]))
    t_end = property(lambda self: float(self.scene["time.t_end"]))
    nsteps = property(lambda self: int(round(self.t_end / self.dt)))  # at the nominal step
    counters = property(lambda self: self.state.counters)
    solves = property(lambda self: self.state.counters.solves)
    remesh_h = property(lambda self: self.state.remesh_h)
    stopped_at_neck = property(lambda self: self.state.stopped == "stopped_at_neck")
    stopped_at_contact = property(lambda self: self.state.stopped == "stopped_at_contact")

    def free_energy(self, **kwargs) -> float:
        """E_b + E_p + E_c of the current shape (:meth:`Membrane.free_energy`)."""
        return self.model.free_energy(**kwargs)

    def solve(self, dt: float, step: int, t: float) -> tuple[float, Solves]:
        """A step's solves by hand at the current shape (studies that step a run themselves):
        X^n's contact load, the solve within the move limit and the scheme's other solves.
        Returns the step length used and the record :meth:`advance` takes."""
        load = self.scheme.contact_load(self.model)
        dt, source = self.controller.limit(self.model, self.scheme, load, (step, t), dt)
        return dt, self.scheme.complete(self.model, dt, load, source, (step, t))

    def advance(self, dt: float, solves: Solves, step: int, t: float) -> None:
        """X^{n+1} from :meth:`solve`'s record (no checks, no redistribution)."""
        x_prev = self.model.positions()
        self.scheme.advance(self.model, dt, solves, (step, t))
        self.scheme.accepted(self.model, dt, solves, x_prev)

    def run(self, out: str | Path | None = None, progress: bool = True, overwrite: bool = False,
            monitors: tuple[Monitor, ...] = (), events: tuple = ()) -> list[dict[str, float]]:
        """Run the scene; write to ``out`` if given. Returns the time-series rows.

        A new run needs ``out`` new or empty; ``overwrite`` replaces an earlier run folder
        (never a folder with files of other origin, the working directory or home:
        :func:`membrane_fem.output.prepare_folder`). A resumed simulation continues in its
        own folder. ``monitors`` (:class:`membrane_fem.monitors.Monitor`) see every row and
        frame; ``events`` are stop conditions on the rows
        (:class:`membrane_fem.events.StopWhen`). Raises :class:`RunFailure` after writing the
        last good state; a signal ends the run with ``self.outcome.status == "interrupted"``.
        """
        ck, scene = self.resume, self.scene
        if out is not None:
            out = Path(out)
            if ck is None:
                out = prepare_folder(self.comm, out, overwrite)
        columns = list(self.model.columns)
        rows = Rows()
        parts: list[Monitor] = [rows, Progress(self.t_end, progress and self.comm.rank == 0)]
        if out is not None:
            parts += folder_monitors(self.comm, out, scene, columns, ck)
            if ck is not None and scene["time.stop_at_neck"]:
                self._restore_necks(out, int(ck["frames"]))
        integrator = Integrator(
            scene, self.model, self.state, scheme=self.scheme, controller=self.controller,
            events=Events(scene, self.comm, self.state, user=tuple(events)),
            monitors=[*parts, *monitors], out=out,
            frames=out is not None or scene["time.stop_at_neck"],
            rows=int(ck["rows"]) if ck is not None else 0,
            nframes=int(ck["frames"]) if ck is not None else 0)
        try:
            self.outcome = integrator.run()
        finally:
            self.model, self.state = integrator.model, integrator.state
        return rows.rows

    def _restore_necks(self, out: Path, nframes: int) -> None:
        """On a resume, the neck series and the first-contact time of the frames and rows
        already written, so ``time.stop_at_neck`` sees the whole run."""
        data = None
        if self.comm.rank == 0:
            necks = analysis.neck_series(out, frames=nframes)
            ts = analysis.read_timeseries(out)
            hit = np.flatnonzero(ts.get("contact_flagged", np.zeros(0)) > 0)
            data = ({k: list(map(float, necks[k])) for k in ("t", "r_neck", "h")},
                    float(ts["t"][hit[0]]) if len(hit) else None)
        self.state.necks, self.state.t_contact = self.comm.bcast(data, root=0)


def from_checkpoint(folder: str | Path, overrides: dict[str, Any] | None = None,
                    comm: MPI.Comm = MPI.COMM_WORLD) -> Simulation:
    """The simulation of a run folder at its checkpoint, for studies that step it by hand
    (scripts/contact_jumps.py, scripts/redistribution_energy.py): the stored scene with
    ``overrides`` (any keys; this is not a resume, nothing is written)."""
    scene = sc.load(Path(folder) / "scene.toml", overrides or {})
    return Simulation(scene, comm, resume=checkpoint.read(Path(folder), comm))
