"""Time schemes: how a step from X^n is solved and taken (docs/formulation.md, "Time stepping").

A scheme works in three calls, each on the :class:`~membrane_fem.model.Membrane` at X^n:

1. :meth:`solve` with the step ``dt`` and X^n's contact load: the step's first Onsager solve
   (the step controller may call it again with a shorter ``dt``);
2. :meth:`complete`: whatever else the step's row needs, returning a :class:`Solves` record of
   the velocities the update uses (the solver's fields then hold what the row shows);
3. :meth:`advance`: X^{n+1} into the mesh from that record, and the step's error estimate
   (with error control). The controller runs it as a trial when it may reject the step.

``euler``: X^{n+1} = X^n + dt v(X^n; dt), first order. ``extrapolated``: two half steps and
Richardson extrapolation, X^{n+1} = 2 X_{1/2,1/2} - X_euler, second order, three solves.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from membrane_fem.model import Load, Membrane
from membrane_fem.state import Counters, RunFailure


@dataclasses.dataclass
class Solves:
    """What a step's solves at X^n leave for its update: the load of X^n, the area source of
    the full step and, for the extrapolated scheme, the full- and half-step velocities."""

    load: Load
    source: float
    v_euler: np.ndarray | None = None
    v_half: np.ndarray | None = None


class Euler:
    """Linearly implicit Euler: one solve per step."""

    name = "euler"
    solves_per_step = 1

    def solve(self, model: Membrane, dt: float, load: Load, at: tuple[int, float]) -> float:
        """The step's solve at X^n; returns the area source used."""
        return model.solve(dt, load, at=at)

    def complete(self, model: Membrane, dt: float, load: Load, source: float,
                 at: tuple[int, float]) -> Solves:
        return Solves(load, source)

    def advance(self, model: Membrane, dt: float, solves: Solves, at: tuple[int, float], *,
                tolerance: float = 0.0, hold_contact: bool = True) -> float | None:
        """X^{n+1} = X^n + dt v^n. No error estimate."""
        model.solver.move(dt)
        return None


class Extrapolated(Euler):
    """Two half steps and Richardson extrapolation (second order; three solves per step).

    The row of step n shows the Richardson velocity v_R = 2 v(X^n; dt/2) - v(X^n; dt), the
    instantaneous Onsager velocity at X^n to O(dt^2), so its power budget closes to O(dt^2).
    With error control, the estimate is the relative difference of the free energies of the
    Euler and the two-half-step shapes (:meth:`membrane_fem.model.Membrane.energy_error`).
    """

    name = "extrapolated"
    solves_per_step = 3

    def __init__(self, counters: Counters) -> None:
        self.counters = counters

    def complete(self, model: Membrane, dt: float, load: Load, source: float,
                 at: tuple[int, float]) -> Solves:
        """The first half-step solve at X^n, and v_R (and the tension and the applied load,
        combined alike) in the solver's fields for the row."""
        s = model.solver
        ve, le = s.v.x.array.copy(), s.lam.x.array.copy()
        fe, has_load = s.load.x.array.copy(), s.has_load
        # the contact load of X^n again, and the area source of the full step
        model.solve(0.5 * dt, load, at=at, source=source)
        v_half = s.v.x.array.copy()
        s.v.x.array[:] = 2.0 * v_half - ve
        s.lam.x.array[:] = 2.0 * s.lam.x.array - le
        if has_load:
            s.load.x.array[:] = 2.0 * s.load.x.array - fe
        return Solves(load, source, v_euler=ve, v_half=v_half)

    def advance(self, model: Membrane, dt: float, solves: Solves, at: tuple[int, float], *,
                tolerance: float = 0.0, hold_contact: bool = True) -> float | None:
        """X^{n+1} = 2 X_{1/2,1/2} - X_euler, the second half step with its own contact load
        and solve at X_{1/2}; if the extrapolated shape would invert an element, the
        two-half-step shape is kept instead. With ``tolerance``, returns the error estimate.

        ``hold_contact`` (with ``tolerance``): the second half step's force takes X^n's
        subdivision and pairs, so that the force is continuous within the step
        (docs/formulation.md, "The second half step's force is held too").
        """
        step, t = at
        x = model.mesh.geometry.x
        v = model.solver.v.x.array
        x0 = x.copy()
        held = None
        if tolerance:
            # kappa is that of X^n after the solves, and E_c that of the step's load, which
            # the solve evaluated at X^n (the contact module's last evaluation: held() is its)
            f0 = model.free_energy(curvature=False, contact=model.contact_result)
            held = model.contact.held() if model.contact is not None else None
        v[:] = solves.v_euler
        model.solver.move(dt)
        x_euler = x.copy()
        x[:] = x0
        v[:] = solves.v_half
        model.solver.move(0.5 * dt)
        hold = held if hold_contact else None
        model.solve(0.5 * dt, model.contact_load(hold=hold), at=at, source=solves.source)
        model.solver.move(0.5 * dt)
        x_half = x.copy()
        error = model.energy_error(f0, x_euler, x_half, tolerance, held) if tolerance else None
        x[:] = 2.0 * x_half - x_euler
        if model.inversion.count():
            x[:] = x_half
            self.counters.extrapolation_rejected += 1
            ninv = model.inversion.count()
            if ninv:
                x[:] = x0
                raise RunFailure(step + 1, t + dt, f"{ninv} inverted element(s) after the two "
                                                   "half steps; try a smaller time.dt",
                                 mesh_failure=True)
        return error


def make_scheme(name: str, counters: Counters) -> Euler:
    """The scheme of ``time.scheme``."""
    if name == "euler":
        return Euler()
    if name == "extrapolated":
        return Extrapolated(counters)
    raise ValueError(f"unknown time.scheme {name!r}")

