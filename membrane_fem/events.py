"""Events of the time loop (PETSc's ``TSEvent`` and ``TSSetMaxSteps``): what ends a run, stops
it, or asks for a new mesh. Each is a small object the loop asks at one point of a step; a user's
own stop condition is one more object with an ``after_row`` (see :class:`StopWhen`).

- before the step: :class:`EndTime` (``time.t_end``: this step is the last);
- after the step's row: :class:`StopAtContact` (``time.stop_at_contact``), user conditions;
- after a frame: :class:`StopAtNeck` (``time.stop_at_neck``);
- after the outputs: :class:`Signal` (SIGTERM, Ctrl-C: stop with a checkpoint) and
  :class:`RemeshOnQuality` (``mesh.remesh_quality``);
- before the update: :class:`MaxSteps`; after it: :class:`Stall` (``time.stall_steps``).
"""

from __future__ import annotations

import collections
from typing import Any, Callable

import numpy as np
from mpi4py import MPI

from membrane_fem import analysis
from membrane_fem.log import get_logger
from membrane_fem.state import RunFailure, State

log = get_logger()

#: Set by a signal handler (membrane_fem.cli: SIGTERM, SIGINT); :class:`Signal` checks it once
#: per step on all ranks together.
STOP_REQUESTED: dict[str, int | None] = {"signal": None}


def request_stop(signum: int) -> None:
    """Ask the running time loop to stop cleanly after the current step."""
    STOP_REQUESTED["signal"] = signum


def install_signal_handlers() -> None:
    """SIGTERM (a batch system's limit) and Ctrl-C stop the run after the current step, with a
    checkpoint of it (:class:`Signal`); a second signal stops at once (KeyboardInterrupt)."""
    import signal

    def _terminate(signum, frame):
        if STOP_REQUESTED["signal"] is not None:
            raise KeyboardInterrupt(f"signal {signum}")
        request_stop(signum)

    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, _terminate)


class EndTime:
    """``time.t_end``: the step at t_end is the last (its row and frame are written)."""

    def __init__(self, t_end: float, dt: float) -> None:
        self.t_end, self.tol = t_end, 1e-9 * dt

    def reached(self, state: State) -> bool:
        return self.t_end - state.t <= self.tol

    def clip(self, state: State, dt: float) -> float:
        """The trial step, not past t_end."""
        return dt if self.reached(state) else min(dt, self.t_end - state.t)

    def snap(self, t: float) -> float:
        return self.t_end if self.t_end - t < self.tol else t


class StopAtContact:
    """``time.stop_at_contact``: the first row with a face flagged for contact is the last
    (t_b); the first-contact time is kept for :class:`StopAtNeck` either way."""

    reason = "stopped_at_contact"

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled

    def after_row(self, state: State, row: dict[str, float]) -> bool:
        flagged = row.get("contact_flagged", 0.0) > 0
        if state.t_contact is None and flagged:
            state.t_contact = state.t
        return self.enabled and flagged


class StopWhen:
    """A user's stop condition on the step's row: ``StopWhen(lambda row: row["E_b"] > 20)``
    ends the run at the first row where it holds (status ``finished``)."""

    def __init__(self, condition: Callable[[dict[str, float]], bool], name: str = "user") -> None:
        self.condition, self.reason = condition, f"stopped_by_{name}"

    def after_row(self, state: State, row: dict[str, float]) -> bool:
        return bool(self.condition(row))


class StopAtNeck:
    """``time.stop_at_neck``: t_f, the neck radius at most the mesh resolution after three
    narrowing frames, after first contact (docs/analysis.md). Folding comes after the
    collapse: with contact the stop waits for first contact."""

    def __init__(self, with_contact: bool) -> None:
        self.with_contact = with_contact

    def after_frame(self, state: State) -> bool:
        if self.with_contact and state.t_contact is None:
            return False
        necks = {k: np.array(v) for k, v in state.necks.items()}
        if analysis.folding_time(necks, after=state.t_contact) is None:
            return False
        log.info("step %d (t = %.6g): neck radius %.4g <= mesh resolution %.4g: t_f reached",
                 state.step, state.t, necks["r_neck"][-1], necks["h"][-1])
        state.stopped = "stopped_at_neck"
        return True


class Signal:
    """SIGTERM or Ctrl-C (:func:`request_stop`): all ranks stop together after this step,
    with a checkpoint of it."""

    def __init__(self, comm: MPI.Comm) -> None:
        self.comm = comm

    def requested(self) -> bool:
        return self.comm.allreduce(STOP_REQUESTED["signal"] is not None, op=MPI.LOR)


class RemeshOnQuality:
    """``mesh.remesh_quality``: a new connectivity when the minimum element quality falls
    below the threshold (not on a replayed step, not on the last)."""

    def __init__(self, quality: float) -> None:
        self.quality = quality

    def due(self, state: State, row: dict[str, float], final: bool) -> bool:
        return (0.0 < row["min_quality"] < self.quality and not state.replay and not final)


class MaxSteps:
    """``time.max_steps``: a run that would need more steps fails, its state written."""

    def __init__(self, max_steps: int) -> None:
        self.max_steps = max_steps

    def check(self, state: State) -> None:
        if state.step + 1 > self.max_steps:
            raise RunFailure(state.step, state.t, f"time.max_steps = {self.max_steps} reached "
                                                  "before time.t_end")


class Stall:
    """``time.stall_steps``: a run whose last N steps together advanced t by less than
    time.dt / 1000 has stalled (docs/robustness.md) and fails, its state written."""

    def __init__(self, steps: int, dt: float, t: float) -> None:
        self.steps, self.dt = steps, dt
        self.recent: collections.deque[float] = collections.deque([t], maxlen=steps + 1)

    def check(self, state: State, dt: float) -> None:
        self.recent.append(state.t)
        n = self.steps
        if n and len(self.recent) == n + 1 and self.recent[-1] - self.recent[0] < 1e-3 * self.dt:
            raise RunFailure(state.step, state.t, f"stalled: the last {n} steps advanced t by "
                                                  f"{self.recent[-1] - self.recent[0]:.3g} < "
                                                  f"time.dt / 1000 (last dt {dt:.3g}); see "
                                                  "docs/robustness.md, \"A controller stalled "
                                                  "on a contact switch\"")


class Events:
    """The events of a scene, and the user's stop conditions (objects with ``after_row``)."""

    def __init__(self, scene: dict[str, Any], comm: MPI.Comm, state: State,
                 user: tuple = ()) -> None:
        dt = float(scene["time.dt"])
        self.end = EndTime(float(scene["time.t_end"]), dt)
        self.row_stops = [StopAtContact(scene["time.stop_at_contact"]), *user]
        self.neck = StopAtNeck(scene["contact.enabled"]) if scene["time.stop_at_neck"] else None
        self.signal = Signal(comm)
        self.remesh = (RemeshOnQuality(scene["mesh.remesh_quality"])
                       if scene["mesh.remesh_quality"] else None)
        self.max_steps = MaxSteps(scene["time.max_steps"])
        self.stall = Stall(scene["time.stall_steps"], dt, state.t)

    def reset_stall(self, state: State) -> None:
        """A new mesh for step n: the stall window starts again there."""
        self.stall = Stall(self.stall.steps, self.stall.dt, state.t)

    def after_row(self, state: State, row: dict[str, float], final: bool) -> bool:
        """Whether this row is the last (each condition sees every row; the first that asks
        for a stop before t_end names it in ``state.stopped``)."""
        for event in self.row_stops:
            if event.after_row(state, row) and not final:
                final, state.stopped = True, getattr(event, "reason", "stopped_by_user")
        return final
