"""The step controller (PETSc's ``TSAdapt``, Irksome's ``AdaptiveTimeStepper``): the length of
every step, in one place.

- the move limit (``time.adaptive``): a step whose largest node displacement would exceed
  ``time.max_move``, or whose update would invert an element, is solved again shorter;
- the error control (``time.tolerance``, with the extrapolated or bdf2 scheme): a trial step
  is taken and accepted if its energy-error estimate is within the tolerance, else the same
  step is tried again shorter; step lengths lie on the grid ``time.dt 2^(k/8)``;
- ``time.dt_min`` (a step that would have to be shorter stops the run, with the remedy) and
  ``time.dt_max``; the next step's trial length.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from membrane_fem.model import Load, Membrane
from membrane_fem.schemes import Euler, Solves
from membrane_fem.state import Counters, RunFailure


@dataclasses.dataclass
class Trial:
    """An error-controlled trial of step n: X^{n+1} (None: rejected) and its estimate (NaN:
    below round-off, accepted; inf: the two half steps inverted an element)."""

    x_next: np.ndarray | None
    error: float


class StepController:
    """Chooses, accepts and rejects steps.

    Args:
        scene: The resolved scene (``time.*``).
        counters: The run's counters (rejected and unresolved steps).
    """

    def __init__(self, scene: dict[str, Any], counters: Counters) -> None:
        self.dt = float(scene["time.dt"])
        self.adaptive = scene["time.adaptive"]
        self.max_move = scene["time.max_move"]
        self.dt_min = scene["time.dt_min"]
        self.dt_max = scene["time.dt_max"]
        self.tolerance = scene["time.tolerance"]
        self.hold_contact = scene["time.hold_contact"]
        self.redistribution = scene["mesh.redistribute"]
        self.counters = counters

    @property
    def error_control(self) -> bool:
        return bool(self.tolerance)

    def start_dt(self, dt_trial: float) -> float:
        """The trial length of a resumed step: the checkpoint's, with fixed steps at most the
        nominal step (a resume may shorten ``time.dt``)."""
        return dt_trial if self.tolerance else min(dt_trial, self.dt)

    def limit(self, model: Membrane, scheme: Euler, load: Load, at: tuple[int, float],
              dt: float) -> tuple[float, float]:
        """The step's solve at X^n within the move limit: returns the step length used and
        the area source of its solve.

        With ``time.adaptive``, a step whose largest node displacement ``dt max|v|`` would
        exceed ``time.max_move``, or whose update would invert an element, is solved again with
        a shorter ``dt`` (the linearly implicit bending term depends on ``dt``). The run stops
        below ``time.dt_min``.
        """
        step, t = at
        for _ in range(20):
            source = scheme.solve(model, dt, load, at)
            if not self.adaptive:
                return dt, source
            move = dt * model.max_speed()
            if move <= self.max_move * (1.0 + 1e-9):
                ninv = model.trial_inversions(dt)
                if not ninv:
                    return dt, source
                why = f"{ninv} element(s) would invert"
                dt = 0.25 * dt
            else:
                why = f"speed {move / dt:.3g}"
                dt = 0.9 * dt * self.max_move / move
            if dt < self.dt_min:
                if why.endswith("invert"):
                    hint = ("the mesh is too distorted for the motion" +
                            ("" if self.redistribution else "; try mesh.redistribute = true"))
                else:
                    hint = "the shape is moving too fast for the mesh"
                    if step == 0:  # e.g. the mesh-scale modes of the initial noise
                        hint += "; if this is a start-up transient, lower time.dt_min"
                raise RunFailure(step, t, f"the step limiter needs dt = {dt:.3g} < time.dt_min "
                                          f"= {self.dt_min:.3g} ({why}); {hint}",
                                 mesh_failure=why.endswith("invert"))
        raise RunFailure(step, t, "the step limiter did not settle in 20 solves")

    def trial(self, model: Membrane, scheme: Euler, solves: Solves, at: tuple[int, float],
              dt: float) -> Trial:
        """The scheme's step as a trial: X^{n+1} if the error estimate is within the
        tolerance. X^n and the solver's fields of X^n (what the row and the frame of step n
        show) are put back either way."""
        saved = model.save_fields()
        x0 = model.positions()
        try:
            error = scheme.advance(model, dt, solves, at, tolerance=self.tolerance,
                                   hold_contact=self.hold_contact)
            x_next = model.positions()
        except RunFailure:  # inverted even after the two half steps: a shorter step
            error, x_next = math.inf, None
        model.set_positions(x0)
        model.restore_fields(saved)
        if math.isnan(error):  # unresolved (round-off): accepted
            self.counters.steps_unresolved += 1
            return Trial(x_next, error)
        return Trial(x_next if error <= self.tolerance else None, error)

    def retry(self, dt: float, error: float, at: tuple[int, float]) -> float:
        """The shorter trial length after a rejected step (the run stops below dt_min)."""
        self.counters.steps_rejected += 1
        dt = self.on_grid(dt * max(0.2, min(0.9, 0.9 * self.tolerance / error)))
        if dt < self.dt_min:
            hint = "lower time.dt_min to follow it, or raise time.tolerance"
            raise RunFailure(*at, f"the error control needs dt = {dt:.3g} < time.dt_min = "
                                  f"{self.dt_min:.3g}; {hint}")
        return dt

    def next_dt(self, dt: float, max_speed: float, error: float) -> float:
        """The trial length of the next step after an accepted step of length ``dt``.

        Back toward the nominal step (at most x1.5 per step), or with ``time.tolerance`` the
        step the error estimate asks for (err, the relative error of the step's energy change,
        is O(dt), so dt_new = 0.9 dt tol / err, within [dt / 5, 1.5 dt]), never above
        ``time.dt_max``; with the limiter, within the move limit at the current speed (so that
        re-solves are rare).
        """
        tol = self.tolerance
        grow = 1.5
        if tol:
            if math.isnan(error):  # unresolved: the nominal step, as fixed steps (from below
                grow = min(1.5, self.dt / dt)  # at most x1.5 per step)
            else:
                grow = 1.5 if error == 0.0 else min(1.5, max(0.2, 0.9 * tol / error))
        dt = min(self.dt_max, grow * dt)
        if not tol:  # fixed steps: the nominal step, or shorter where the limiter needs it
            dt = min(dt, self.dt)
        if self.adaptive and max_speed > 0:
            dt = min(dt, 0.95 * self.max_move / max_speed)
        return self.on_grid(dt) if tol else dt

    def on_grid(self, dt: float) -> float:
        """``dt`` rounded down to the geometric grid time.dt 2^(k/8) (steps 9% apart).

        The controller's proposals are smooth functions of the state, and the error estimate
        (a ratio of energy differences) carries the partition's round-off amplified ~1e7;
        on the grid every partition takes the very same steps (unless a proposal falls within
        ~1e-8 of a grid point)."""
        k = math.floor(8.0 * math.log2(dt / self.dt) + 1e-9)
        return self.dt * 2.0 ** (k / 8.0)
