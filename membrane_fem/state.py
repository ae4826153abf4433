"""The state of a run between steps: plain data, checkpointable (PETSc TS's solution and step
counters, Irksome's ``t`` and ``dt``).

The shape X^n itself lives in the mesh of the :class:`membrane_fem.model.Membrane`; a
checkpoint (membrane_fem/checkpoint.py) stores it next to this state's fields, and
:meth:`State.from_checkpoint` reads them back. The model has no history beyond the shape.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any


class RunFailure(RuntimeError):
    """A run stopped by a failed solve, non-finite values or an inverted element.

    ``mesh_failure`` marks a stop that a new connectivity may cure (an element would invert).
    ``last_good_t``: the time of the state a resume continues from, when it is not the run's
    current one (a frame that intersects itself is not checkpointed).
    """

    def __init__(self, step: int, t: float, cause: str, mesh_failure: bool = False,
                 last_good_t: float | None = None) -> None:
        super().__init__(f"step {step} (t = {t:.6g}): {cause}")
        self.step, self.t, self.cause = step, t, cause
        self.mesh_failure = mesh_failure
        self.last_good_t = last_good_t


@dataclasses.dataclass
class Counters:
    """What a run counts over its whole life (resumes and remeshes included; status.json)."""

    solves: int = 0
    steps_rejected: int = 0  # by the error control (time.tolerance)
    steps_unresolved: int = 0  # accepted with an estimate below round-off
    extrapolation_rejected: int = 0  # Richardson shapes that would invert (two half steps kept)
    redistribution_rejected: int = 0  # passes that would invert an element
    redistribution_undone: int = 0  # passes undone by the energy gate
    max_intersections: int = 0  # the largest self-intersection count of a frame
    remeshes: int = 0
    scheme_restarts: int = 0  # bdf2 steps retaken as start steps after repeated rejections


@dataclasses.dataclass
class State:
    """Step n of a run: t^n, the trial step for it, and the run's bookkeeping.

    Attributes:
        step: n.
        t: t^n.
        dt: The trial step of step n (the controller may shorten it).
        resumes: How many times the run was resumed (from a folder or after a remesh).
        replay: Step n is solved again after a resume or a remesh: its row and frame exist.
        wall: Wall seconds of the time loop before this segment.
        remesh_h: The target edge of a remesh (fixed from the first mesh).
        t_contact: The first time a face was flagged for contact.
        necks: Neck radius and resolution per frame (``time.stop_at_neck``).
        stopped: What ended the run (``stopped_at_contact``, ``stopped_at_neck``), if a stop.
    """

    step: int = 0
    t: float = 0.0
    dt: float = 0.0
    resumes: int = 0
    replay: bool = False
    wall: float = 0.0
    remesh_h: float = 0.0
    t_contact: float | None = None
    necks: dict[str, list[float]] = dataclasses.field(
        default_factory=lambda: {"t": [], "r_neck": [], "h": []})
    stopped: str | None = None
    counters: Counters = dataclasses.field(default_factory=Counters)

    def checkpoint(self, *, dt_trial: float, area0: float, rows: int, frames: int, order: int,
                   wall: float, volume0: float | None = None) -> dict[str, Any]:
        """The scalars of a checkpoint of this state (the names of checkpoint.npz; volume0
        is NaN without solute)."""
        c = self.counters
        return {"step": self.step, "t": self.t, "dt_trial": dt_trial, "area0": area0,
                "volume0": math.nan if volume0 is None else volume0,
                "solves": c.solves, "max_intersections": c.max_intersections, "rows": rows,
                "frames": frames, "segment": self.resumes, "order": order,
                "remesh_h": self.remesh_h, "remeshes": c.remeshes, "wall": wall,
                "steps_rejected": c.steps_rejected, "steps_unresolved": c.steps_unresolved,
                "extrapolation_rejected": c.extrapolation_rejected,
                "redistribution_rejected": c.redistribution_rejected,
                "redistribution_undone": c.redistribution_undone,
                "scheme_restarts": c.scheme_restarts}

    @classmethod
    def from_checkpoint(cls, ck: dict[str, Any]) -> State:
        """The state a checkpoint holds, to resume at its step (solved again, not written)."""
        counters = Counters(**{f.name: int(ck[f.name]) for f in dataclasses.fields(Counters)
                               if f.name in ck})
        return cls(step=int(ck["step"]), t=float(ck["t"]), dt=float(ck["dt_trial"]),
                   resumes=int(ck["segment"]) + 1, replay=True,
                   wall=float(ck.get("wall", 0.0)), remesh_h=float(ck.get("remesh_h", 0.0)),
                   counters=counters)
