"""The time loop, built from parts (PETSc's ``TSSolve``; docs/formulation.md, "Time stepping").

For n = 0, 1, ... (t^n on the nominal grid n dt while the nominal step is taken):

1. the contact load of X^n, and the step's solve at X^n within the move limit
   (:class:`~membrane_fem.controller.StepController`, :mod:`membrane_fem.schemes`);
2. the row of step n (energies, power budget, quality; :meth:`Membrane.observe`) and the
   events that end the run with it (:mod:`membrane_fem.events`);
3. with error control, the trial X^{n+1}: rejected, the same step again shorter;
4. the outputs (:mod:`membrane_fem.monitors`): the row, a frame every ``output.every`` steps,
   a checkpoint at frames, stops and remeshes;
5. a stop (t_end, a stop condition, a signal), a remesh (a new mesh for X^n, in memory; then
   step n again), or X^{n+1}: the update, its checks, tangential redistribution, the next dt.

A failed solve, non-finite values or an inverted element stop the run (:class:`RunFailure`)
after the last good state X^n has been written; an element that would invert is cured by a
remesh from the last checkpoint when ``mesh.remesh_quality`` is set.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from pathlib import Path
from typing import Any

from membrane_fem import analysis, remeshing
from membrane_fem.controller import StepController, Trial
from membrane_fem.events import Events
from membrane_fem.geometry import gather_surface
from membrane_fem.intersect import self_intersections
from membrane_fem.log import get_logger
from membrane_fem.model import Membrane
from membrane_fem.monitors import Frame, Monitor, Outcome
from membrane_fem.schemes import Euler, Solves
from membrane_fem.state import RunFailure, State

log = get_logger()


@dataclasses.dataclass
class Snapshot:
    """The state at the last checkpoint, in memory: where a remesh after a failed step starts."""

    state: State
    surface: tuple
    dt_trial: float
    area0: float | None
    volume0: float | None
    rows: int
    frames: int


class Integrator:
    """One run of a scene from a state: the loop of the module docstring.

    Args:
        scene: The resolved scene.
        model: The membrane at the state's shape.
        state: Step, time, trial step and bookkeeping (:class:`membrane_fem.state.State`).
        scheme: :func:`membrane_fem.schemes.make_scheme`.
        controller: The step controller.
        events: The scene's events (and the user's stop conditions).
        monitors: Called in order at every row, frame, checkpoint and at the end.
        out: The run folder (None: nothing written; remeshing works in memory either way).
        frames: Write frames (an output folder, or a neck stop that needs them).
        rows, nframes: Rows and frames already written (a resume).
    """

    def __init__(self, scene: dict[str, Any], model: Membrane, state: State, *, scheme: Euler,
                 controller: StepController, events: Events, monitors: list[Monitor],
                 out: Path | None, frames: bool, rows: int = 0, nframes: int = 0) -> None:
        self.out = out
        self.scene, self.model, self.state = scene, model, state
        self.comm = model.comm
        self.scheme, self.controller, self.events = scheme, controller, events
        self.monitors = monitors
        self.writes_frames = frames
        self.nrows, self.nframes = rows, nframes
        self.dt = float(scene["time.dt"])
        self.dt_trial = state.dt
        self.last_checkpoint = (copy.deepcopy(state) if state.replay else None)
        self.snapshot: Snapshot | None = None
        self.last_remesh_step = -1
        self._t_wall = time.perf_counter()
        self._warned = False
        #: wall seconds in the monitors (rows, frames, shape series, checkpoints)
        self.output_seconds = 0.0

    def wall(self) -> float:
        """Wall seconds of the time loop over the whole run (resumes and remeshes added)."""
        return self.state.wall + time.perf_counter() - self._t_wall

    def call(self, hook: str, *args) -> None:
        """Each monitor's ``hook``, in order (a monitor may have only some of the hooks); the
        time they take is ``output_seconds``."""
        tick = time.perf_counter()
        for m in self.monitors:
            fn = getattr(m, hook, None)
            if fn is not None:
                fn(self, *args)
        self.output_seconds += time.perf_counter() - tick

    def run(self) -> Outcome:
        """Run to the end; the monitors' ``finish`` always runs. Raises :class:`RunFailure`."""
        while True:
            try:
                return self.finish(self.loop())
            except KeyboardInterrupt:  # a second signal: at once, the last checkpoint stands
                self.finish(Outcome("interrupted"))
                raise
            except RunFailure as e:
                if self.recover(e):
                    continue
                log.error("run stopped at %s; last good state t = %.6g written", e,
                          self.state.t if e.last_good_t is None else e.last_good_t)
                if self.writes_frames and self._last_frame != self.state.step:
                    self.write_frame()
                self.finish(Outcome("failed", e))
                raise

    def loop(self) -> Outcome:
        """Steps until the run ends: the module docstring's 1-5."""
        ctl, ev = self.controller, self.events
        self._last_frame = -1
        while True:
            state, model = self.state, self.model  # a remesh replaces the membrane
            at = (state.step, state.t)
            final = ev.end.reached(state)
            self.dt_trial = ev.end.clip(state, state.dt)
            load = self.scheme.contact_load(model)
            dt, source = ctl.limit(model, self.scheme, load, at, self.dt_trial)
            solves = self.scheme.complete(model, dt, load, source, at)
            row = self.observe(dt)
            final = ev.after_row(state, row, final)
            trial = None
            if ctl.error_control and not final:
                trial = ctl.trial(model, self.scheme, solves, at, dt)
                if trial.x_next is None:  # rejected: the same step again, shorter
                    state.dt = ctl.retry(dt, trial.error, at)
                    self.scheme.rejected()
                    continue
                row["step_error"] = trial.error
            self.call("row", row)
            self.nrows += 0 if state.replay else 1
            frame_step = state.step % self.scene["output.every"] == 0 or final
            frame = None
            if frame_step and not state.replay and self.writes_frames:
                frame = self.write_frame()
                if ev.neck is not None and not final:
                    final = ev.neck.after_frame(state)
            stop = ev.signal.requested()
            remesh = ev.remesh is not None and ev.remesh.due(state, row, final)
            if frame_step or stop or remesh:
                self.checkpoint(frame)
            self.call("step_done", row)
            if stop:
                return Outcome("interrupted")
            if remesh:
                self.remesh(self.snapshot)
                continue
            if final:
                return Outcome("finished")
            ev.max_steps.check(state)
            self.advance(dt, solves, trial, row)
            state.dt = ctl.next_dt(dt, row["max_speed"], trial.error if trial else 0.0)

    def observe(self, dt: float) -> dict[str, float]:
        """The row of step n; a non-finite value stops the run."""
        row = self.model.observe(self.state.step, self.state.t, dt)
        bad = [k for k, v in row.items() if not math.isfinite(v)]
        if bad:
            raise RunFailure(self.state.step, self.state.t, f"non-finite {', '.join(bad)}")
        return row

    def advance(self, dt: float, solves: Solves, trial: Trial | None,
                row: dict[str, float]) -> None:
        """X^{n+1} (the accepted trial, or the scheme's update), its checks, redistribution,
        and t^{n+1}."""
        state, model = self.state, self.model
        x_prev = model.positions()
        if trial is not None:
            model.set_positions(trial.x_next)
        else:
            self.scheme.advance(model, dt, solves, (state.step, state.t))
        if not model.finite():
            model.set_positions(x_prev)
            raise RunFailure(state.step + 1, state.t + dt, "non-finite node positions")
        # with the limiter, the controller has already tested this very update (and some
        # schemes test their own)
        ninv = (0 if self.controller.adaptive or self.scheme.checks_inversion
                else model.inversion.count())
        if ninv:
            model.set_positions(x_prev)
            raise RunFailure(state.step + 1, state.t + dt,
                             f"{ninv} inverted element(s) after the update; try a smaller "
                             "time.dt or a finer mesh", mesh_failure=True)
        self.scheme.accepted(model, dt, solves, x_prev)
        model.redistribute(x_prev, row["D"] * dt)
        state.step += 1
        # t^n = n dt exactly while the nominal step is taken (no round-off drift)
        on_grid = dt == self.dt and state.t == (state.step - 1) * self.dt
        state.t = self.events.end.snap(state.step * self.dt if on_grid else state.t + dt)
        state.replay = False
        self.events.stall.check(state, dt)

    def write_frame(self) -> Frame:
        """Frame diagnostics of X^n (surface, self-intersections, neck) to the monitors."""
        state, scene, model = self.state, self.scene, self.model
        surface, n = None, -1
        if (scene["analysis.intersections"] or scene["output.snapshots"]
                or scene["time.stop_at_neck"]):
            surface = gather_surface(model.mesh)
        if scene["analysis.intersections"]:
            n = len(self_intersections(*surface)) if self.comm.rank == 0 else 0
            n = self.comm.bcast(n, root=0)
            state.counters.max_intersections = max(state.counters.max_intersections, n)
            if (n and model.contact is not None and not self._warned
                    and not scene["time.stop_at_intersection"]):
                log.warning("step %d (t = %.6g): the surface intersects itself (%d triangle "
                            "pairs) despite contact; try a larger contact.gap or depth",
                            state.step, state.t, n)
                self._warned = True
        if scene["time.stop_at_neck"]:  # the t_f detector of docs/analysis.md on this frame
            neck = None
            if self.comm.rank == 0:
                neck = analysis.frame_neck(*surface)
            r_neck, h = self.comm.bcast(neck, root=0)
            for key, value in (("t", state.t), ("r_neck", r_neck), ("h", h)):
                state.necks[key].append(value)
        frame = Frame(self.nframes, state.step, state.t, surface, n)
        self.call("frame", frame)
        self.nframes += 1
        self._last_frame = state.step
        if n > 0 and model.contact is not None and scene["time.stop_at_intersection"]:
            self._stop_intersecting(n)
        return frame

    def _stop_intersecting(self, n: int) -> None:
        """Stop at a frame that intersects itself (written, not checkpointed): the last
        checkpoint, the frame before, is the state to resume from."""
        state, ck = self.state, self.last_checkpoint
        if ck is None or ck.step == state.step:
            since, good = "the first frame", None
        else:
            since, good = f"the frame of t = {ck.t:.6g}", ck.t
        folder = self.out if self.out is not None else "RUN"
        raise RunFailure(state.step, state.t,
                         f"the surface passed through itself ({n} triangle pairs) since {since} "
                         "despite contact; to go on from there with finer contact points: "
                         f"./mf run --resume {folder} --set contact.depth="
                         f"{self.scene['contact.depth'] + 1}", last_good_t=good)

    def checkpoint(self, frame: Frame | None) -> None:
        """The state of step n to the monitors (checkpoint.npz) and, for a remesh, in memory."""
        self.call("checkpoint", frame)
        self.last_checkpoint = copy.deepcopy(self.state)
        if self.events.remesh is not None:
            surface = frame.surface if frame is not None and frame.surface is not None \
                else gather_surface(self.model.mesh)
            self.snapshot = Snapshot(copy.deepcopy(self.state), surface, self.dt_trial,
                                     self.model.area0, self.model.volume0, self.nrows,
                                     self.nframes)

    def recover(self, e: RunFailure) -> bool:
        """A step-limiter stop for an element that would invert, with ``mesh.remesh_quality``:
        remesh the last checkpoint's shape and go on from it (once per checkpoint)."""
        snap = self.snapshot
        if not (e.mesh_failure and self.events.remesh is not None and snap is not None
                and snap.state.step > self.last_remesh_step):
            return False
        log.info("remeshing the checkpoint of step %d to get past the stop", snap.state.step)
        counters = self.state.counters  # one object, shared by the scheme and the controller
        self.state = copy.deepcopy(snap.state)
        for field in dataclasses.fields(counters):
            setattr(counters, field.name, getattr(self.state.counters, field.name))
        self.state.counters = counters
        self.nrows, self.nframes = snap.rows, snap.frames
        self.call("rollback", snap.rows, snap.frames)
        self.remesh(snap)
        return True

    def remesh(self, snap: Snapshot) -> None:
        """A new connectivity for the snapshot's shape (membrane_fem/remesh.py), a new
        membrane on it, and step n again (its row and frame are written already)."""
        state = self.state
        self.model = remeshing.rebuild(self, snap)
        self.scheme.reset()
        self.last_remesh_step = snap.state.step
        state.counters.remeshes += 1
        state.replay, state.resumes = True, state.resumes + 1
        state.dt = self.controller.start_dt(snap.dt_trial)
        self.events.reset_stall(state)
        self.call("rebuilt")

    def finish(self, outcome: Outcome) -> Outcome:
        if outcome.status == "interrupted":
            ck = self.last_checkpoint
            log.error("run interrupted at step %d (t = %.6g); resume from the checkpoint of "
                      "step %s with --resume %s", self.state.step, self.state.t,
                      ck.step if ck else None, self.out)
        self.call("finish", outcome)
        if outcome.status == "finished":
            log.info("finished %d steps to t = %.6g in %.1f s", self.state.step, self.state.t,
                     self.wall())
        return outcome

