"""Monitors of the time loop (PETSc's ``TSMonitor``): everything a run writes or shows. Each is
a small object with any of the hooks below; the loop calls them in order, and a user's own
monitor is one more object (see :class:`Callback`).

- ``row(run, row)``: every step's row (:class:`TimeSeries`: ``timeseries.csv``);
- ``frame(run, frame)``: every written frame (:class:`Frames`: ``frames.csv``,
  ``frames/NNNN.npz``, ``shapes/NNNN.vtu`` and ``shapes.pvd``);
- ``checkpoint(run, frame)``: the state at frames, stops and remeshes (:class:`Checkpoints`);
- ``rebuilt(run)``: a new mesh after a remesh;
- ``step_done(run, row)``: after the step's outputs (:class:`Progress`);
- ``finish(run, outcome)``: always, at the end, whatever ended the run (:class:`Status`:
  ``status.json``).

``run`` is the :class:`membrane_fem.integrator.Integrator`: ``run.state``, ``run.model``,
``run.scene``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable

import numpy as np

from membrane_fem import checkpoint
from membrane_fem.budget import InstantBudget
from membrane_fem.geometry import geometry_order
from membrane_fem.output import RunOutput
from membrane_fem.profiling import Profile
from membrane_fem.shapes_vtk import ShapeSeries


@dataclasses.dataclass
class Frame:
    """A written frame: its index, the surface as ``gather_surface`` gives it on every rank
    (node coordinates and cells in input numbering on rank 0; None if not gathered) and its
    self-intersection count (-1: not checked)."""

    index: int
    step: int
    t: float
    surface: tuple | None
    intersections: int = -1


@dataclasses.dataclass
class Outcome:
    """How a run ended: ``finished``, ``failed`` (with the failure) or ``interrupted``."""

    status: str
    failure: Exception | None = None


class Monitor:
    """A monitor with no-op hooks; subclass and override what you need."""

    def row(self, run, row: dict[str, float]) -> None: ...

    def frame(self, run, frame: Frame) -> None: ...

    def checkpoint(self, run, frame: Frame | None) -> None: ...

    def rebuilt(self, run) -> None: ...

    def rollback(self, run, rows: int, frames: int) -> None: ...

    def step_done(self, run, row: dict[str, float]) -> None: ...

    def finish(self, run, outcome: Outcome) -> None: ...


class Callback(Monitor):
    """A user's function of every row: ``Callback(lambda row: print(row["t"], row["E_b"]))``."""

    def __init__(self, fn: Callable[[dict[str, float]], Any]) -> None:
        self.fn = fn

    def row(self, run, row: dict[str, float]) -> None:
        self.fn(row)


class Rows(Monitor):
    """Every row of this process's run, in memory (what :meth:`Simulation.run` returns)."""

    def __init__(self) -> None:
        self.rows: list[dict[str, float]] = []

    def row(self, run, row: dict[str, float]) -> None:
        self.rows.append(row)

    def rollback(self, run, rows: int, frames: int) -> None:
        step = run.state.step  # solved again: its row comes back
        self.rows = [r for r in self.rows if r["step"] < step]


class TimeSeries(Monitor):
    """``timeseries.csv``: a row per step, flushed (a replayed step's row exists already)."""

    def __init__(self, writer: RunOutput) -> None:
        self.writer = writer

    def row(self, run, row: dict[str, float]) -> None:
        if not run.state.replay:
            self.writer.row(row)

    def rollback(self, run, rows: int, frames: int) -> None:
        self.writer.truncate(rows, frames)


class Frames(Monitor):
    """A written frame: ``frames/NNNN.npz`` (``output.snapshots``), the shape series
    (``output.shapes``: :class:`membrane_fem.shapes_vtk.ShapeSeries`) and its ``frames.csv``
    row."""

    def __init__(self, writer: RunOutput, scene: dict[str, Any]) -> None:
        self.writer = writer
        self.snapshots = scene["output.snapshots"]
        self.shapes_on = scene["output.shapes"]
        self.shapes = None

    def rebuilt(self, run) -> None:
        if self.shapes_on:
            self.shapes = ShapeSeries(run.model.solver, folder=self.writer.folder,
                                      keep=self.writer.nframes)

    def rollback(self, run, rows: int, frames: int) -> None:
        self.shapes = None  # rebuilt on the new mesh, keeping frames 0..frames-1

    def frame(self, run, frame: Frame) -> None:
        if self.shapes_on and self.shapes is None:
            self.rebuilt(run)
        if self.shapes is not None:
            self.shapes.write(frame=frame.index, t=frame.t, surface=frame.surface)
        if self.snapshots and frame.surface is not None and run.comm.rank == 0:
            x, cells = frame.surface
            folder = self.writer.folder / "frames"
            folder.mkdir(exist_ok=True)
            np.savez_compressed(folder / f"{frame.index:04d}.npz", x=x, cells=cells,
                                t=frame.t, step=frame.step)
        self.writer.frame(frame.step, frame.t, frame.intersections)


class Checkpoints(Monitor):
    """``checkpoint.npz``: the state at every frame, at a stop and before a remesh
    (``output.checkpoints``), replaced atomically."""

    def __init__(self, folder: Path, writer: RunOutput) -> None:
        self.folder, self.writer = folder, writer

    def checkpoint(self, run, frame: Frame | None) -> None:
        surface = frame.surface if frame is not None else None
        state = run.state.checkpoint(dt_trial=run.dt_trial, area0=run.model.area0,
                                     volume0=run.model.volume0,
                                     rows=self.writer.nrows, frames=self.writer.nframes,
                                     order=geometry_order(run.model.mesh), wall=run.wall())
        state.update(run.scheme.checkpoint(run.model))
        checkpoint.write(self.folder, run.model.mesh, surface=surface, state=state)


class Progress(Monitor):
    """A tqdm bar on rank 0 (no-op elsewhere or when disabled)."""

    def __init__(self, t_end: float, enabled: bool) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=t_end, unit="t_c", dynamic_ncols=True, mininterval=1.0,
                            bar_format="{l_bar}{bar}| t = {n:.4g}/{total:.4g} [{elapsed}<"
                                       "{remaining}{postfix}]")

    def step_done(self, run, row: dict[str, float]) -> None:
        if self.bar is not None:
            self.bar.n = row["t"]
            self.bar.set_postfix(step=int(row["step"]), dt=f"{row['dt']:.3g}",
                                 E_b=f"{row['E_b']:.5g}", res=f"{row['residual']:.2e}",
                                 refresh=False)
            self.bar.refresh()

    def finish(self, run, outcome: Outcome) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class Status(Monitor):
    """``status.json`` at the end: ``finished`` with the run's counts and timings,
    ``failed`` with the step and cause, or ``interrupted`` with the checkpoint to resume
    from; the folder's files are closed."""

    def __init__(self, writer: RunOutput) -> None:
        self.writer = writer

    def finish(self, run, outcome: Outcome) -> None:
        w, state = self.writer, run.state
        if outcome.status == "failed":
            e = outcome.failure
            w.status("failed", step=e.step, t=e.t, cause=e.cause,
                     last_good_t=state.t if e.last_good_t is None else e.last_good_t,
                     rows=w.nrows)
        elif outcome.status == "interrupted":
            ck = run.last_checkpoint
            w.status("interrupted", step=state.step, t=state.t,
                     checkpoint_step=ck.step if ck else None, checkpoint_t=ck.t if ck else None,
                     rows=w.nrows)
        else:
            c = state.counters
            w.status("finished", steps=state.step, t_end=state.t, wall_seconds=run.wall(),
                     rows=w.nrows, solves=c.solves, max_self_intersections=c.max_intersections,
                     redistribution_rejected=c.redistribution_rejected,
                     redistribution_undone=c.redistribution_undone,
                     extrapolation_rejected=c.extrapolation_rejected,
                     steps_rejected=c.steps_rejected, steps_unresolved=c.steps_unresolved,
                     stopped_at_contact=state.stopped == "stopped_at_contact",
                     stopped_at_neck=state.stopped == "stopped_at_neck",
                     stopped=state.stopped, remeshes=c.remeshes,
                     scheme_restarts=c.scheme_restarts,
                     timings=dict(run.model.solver.timings),
                     linear_solver=dict(run.model.solver.stats))
        w.close()


def folder_monitors(comm, out: Path, scene: dict[str, Any], columns: list[str],
                    resume: dict[str, Any] | None) -> list[Monitor]:
    """The monitors of a run folder, in the order the loop calls them."""
    writer = RunOutput(comm, out, scene, columns, resume=resume)
    monitors: list[Monitor] = [TimeSeries(writer), Frames(writer, scene)]
    if scene["output.instant_budget"]:
        monitors.append(InstantBudget(out, keep=writer.nframes))
    if scene["output.checkpoints"]:
        monitors.append(Checkpoints(out, writer))
    monitors += [Profile(comm, out, rows=writer.nrows if resume is not None else 0),
                 Status(writer)]
    return monitors
