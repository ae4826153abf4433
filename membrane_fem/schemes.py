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
``bdf2``: variable-step BDF2, one solve on the extrapolated shape X* = X^n + dt w^n, second
order; its first step (and the first after a remesh) is an extrapolated step.

After an accepted step the integrator calls :meth:`accepted` (the schemes with a history
update it there); :meth:`checkpoint` and :meth:`restore` carry that history through a
checkpoint, and :meth:`reset` drops it (a remesh).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from mpi4py import MPI

from membrane_fem import contact as mcontact
from membrane_fem.checkpoint import HISTORY
from membrane_fem.geometry import gather_nodes, geometry_dofmap, local_nodes
from membrane_fem.model import AREA_FEEDBACK_DEADBAND, ENERGY_ROUNDOFF, Load, Membrane
from membrane_fem.state import Counters, RunFailure


@dataclasses.dataclass
class Solves:
    """What a step's solves at X^n leave for its update: the load of X^n, the area source of
    the full step and, for the extrapolated scheme, the full- and half-step velocities."""

    load: Load
    source: float
    v_euler: np.ndarray | None = None
    v_half: np.ndarray | None = None
    #: bdf2: the step's velocity v^{n+1} and tension (of the solve at X*); start: a start step
    v_new: np.ndarray | None = None
    lam_new: np.ndarray | None = None
    start: bool = False


class Euler:
    """Linearly implicit Euler: one solve per step."""

    name = "euler"
    solves_per_step = 1
    #: whether :meth:`advance` checks the update for inverted elements itself
    checks_inversion = False

    def contact_load(self, model: Membrane) -> Load:
        """X^n's contact load for the step (with its stiffness under contact.implicit)."""
        return model.contact_load()

    def accepted(self, model: Membrane, dt: float, solves: Solves, x_prev: np.ndarray) -> None:
        """Step n was taken (``x_prev``: X^n's nodes; the mesh holds X^{n+1})."""

    def rejected(self) -> None:
        """The error control rejected the step (it is tried again, shorter)."""

    def reset(self) -> None:
        """Forget the history (a new mesh)."""

    def checkpoint(self, model: Membrane) -> dict[str, np.ndarray]:
        """The history as checkpoint arrays (rank 0: gathered node fields)."""
        return {}

    def restore(self, model: Membrane, ck: dict) -> None:
        """The history of a checkpoint (:func:`membrane_fem.checkpoint.read`)."""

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
    checks_inversion = True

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
        error = None
        if tolerance:
            tick = time.perf_counter()
            error = model.energy_error(f0, x_euler, x_half, tolerance, held)
            model.solver.timings["estimate"] += time.perf_counter() - tick
        x[:] = 2.0 * x_half - x_euler
        if model.inversion.count():
            x[:] = x_half
            self.counters.extrapolation_rejected += 1
            _refuse_inversions(model, x0, at, dt, "the two half steps")
        return error


@dataclasses.dataclass
class History:
    """What a BDF2 step takes of the step before, as arrays of the velocity space V: the mean
    velocity w^n = (X^n - X^{n-1}) / dt_prev of its update (taken before redistribution, which
    moves X^n and, in effect, X^{n-1} alike), the velocity v^n and tension of its solve, and
    dt_prev."""

    w: np.ndarray
    v: np.ndarray
    lam: np.ndarray
    dt: float


@dataclasses.dataclass
class _Pending:
    """The BDF2 solve of the step being taken (the fields the row does not show)."""

    v_new: np.ndarray
    lam_new: np.ndarray
    w_new: np.ndarray
    x_n: np.ndarray
    contact_n: object
    held: object
    power: float  # D - int lambda div v of the solve, at X*


class BDF2(Euler):
    """Variable-step BDF2, linearly implicit at the extrapolated shape: one solve per step.

    With w^n = (X^n - X^{n-1}) / dt_prev, omega = dt / dt_prev and beta = (1 + omega) /
    (1 + 2 omega), the step solves the Onsager problem on X* = X^n + dt w^n (the linear
    extrapolation of the last two shapes to t^{n+1}) with the implicit bending and contact
    terms taken at X^{n+1} = X* + beta dt (v - w^n), and moves there: the variable-step
    BDF2 formula (docs/formulation.md, "Second order in one solve"). Its row at step n shows
    X^n with the velocity v^n of the solve that produced it, the BDF2 velocity at t^n, so the
    row's power budget closes to O(dt^2). The error estimate is the energy defect of the
    step's linearly implicit solve: the solve takes X^ = X* - beta dt w^n to X^{n+1} = X^ +
    beta dt v and dissipates W = beta dt (D - int lambda div_G v) on the way, so
    |Delta E + W| / |W| is the relative error of its energy change, O(dt) like the
    extrapolated scheme's estimate of its Euler step, and computed from two shapes without
    another solve. Delta E is the change of E_b + E_p from X^ to X^{n+1} plus the work against
    the contact force by the trapezoidal rule (that force is the frozen-geometry gradient of
    E_c, not its exact derivative, so E_c's own change would leave an O(1) defect in contact),
    both with the subdivision and pairs of X*. Unlike Milne's device (the difference from the
    quadratic through X^{n-1}, X^n with slope v^n) it vanishes as dt -> 0 whatever the earlier
    steps were, once sigma_max dt < 1 (:meth:`rejected`). The first
    step, and the first after a remesh, is an extrapolated step (three solves).
    """

    name = "bdf2"
    solves_per_step = 1
    checks_inversion = True
    #: consecutive rejections of one step after which it is retaken as a start step
    RESTART_AFTER = 2

    def __init__(self, counters: Counters) -> None:
        self.counters = counters
        self.start = Extrapolated(counters)
        self.history: History | None = None
        self._pending: _Pending | None = None
        self._rejections = 0

    def rejected(self) -> None:
        """After :data:`RESTART_AFTER` rejections of one step, retake it as a start step.

        The defect estimate counts the energy a stiff mode loses within a step: when X^n holds
        mesh-scale content (the noise at t = 0, a kink after a contact switch or a
        redistribution pass), it stays O(1) until sigma_max dt < 1, and the controller would
        follow that relaxation down to dt_min (the 3230-vertex collapse at t = 0.946: dt from
        0.025 to below 1e-8). The extrapolated step's estimate compares two solutions that
        both damp such a mode, and does not."""
        self._rejections += 1
        if self._rejections >= self.RESTART_AFTER and self.history is not None:
            self.reset()
            self.counters.scheme_restarts += 1

    def reset(self) -> None:
        self.history = None
        self._pending = None
        self._rejections = 0

    @staticmethod
    def beta(dt: float, dt_prev: float) -> float:
        omega = dt / dt_prev
        return (1.0 + omega) / (1.0 + 2.0 * omega)

    def contact_load(self, model: Membrane) -> Load:
        # with a history the solve takes the load of X*; X^n's is for the row only
        return model.contact_load(stiffness=self.history is None)

    def solve(self, model: Membrane, dt: float, load: Load, at: tuple[int, float]) -> float:
        """The start step's first solve, or the BDF2 solve on X*: the geometry is X^n again
        afterwards and the solver's velocity the step's mean velocity (X^{n+1} - X^n) / dt,
        for the step limiter."""
        h = self.history
        if h is None:
            return self.start.solve(model, dt, load, at)
        s = model.solver
        x = model.mesh.geometry.x
        first = self._pending is None or not np.array_equal(self._pending.x_n, x)
        x_n = x.copy() if first else self._pending.x_n
        contact_n = model.contact_result if first else self._pending.contact_n
        area_n = model.area()
        x[s.node_of_dof] += dt * h.w.reshape(-1, 3)
        beta = self.beta(dt, h.dt)
        try:
            load_star = model.contact_load()
            held = model.contact.held() if model.contact is not None else None
            source = self._area_source(model, beta * dt, area_n, h.w)
            source = model.solve(beta * dt, load_star, at=at, source=source, history=h.w)
            power = s.dissipation() - (s.scalar(s.tension_work_form) if source else 0.0)
        finally:
            x[:] = x_n
        v_new = s.v.x.array.copy()
        w_new = h.w + beta * (v_new - h.w)
        self._pending = _Pending(v_new, s.lam.x.array.copy(), w_new, x_n, contact_n, held,
                                 power)
        s.v.x.array[:] = w_new
        return source

    @staticmethod
    def _area_source(model: Membrane, dt_c: float, area_n: float, w: np.ndarray) -> float:
        """The uniform div_G v source of the solve on X* (``dt_c`` = beta dt): the area of
        X^{n+1} = X* + dt_c (v - w) is, to first order, A* + dt_c (s A* - int div_G w), so

            s A* = int div_G w - (A* - A^n) / dt_c + b (A_0 - A^n) / max(dt_c, time.dt)

        keeps the area of X^n, the extrapolation's own change compensated (both terms are
        O(dt)), and returns the drift A_0 - A^n at the feedback rate b =
        ``incompressibility.area_feedback`` per nominal step, or per step if the step is
        longer (per step always, a short step would move the shape by the whole drift, a
        displacement the error estimate cannot tell from the flow's; per nominal step always,
        a step 13 times longer than time.dt overshot a drift of 5e-4 to -4e-3 on the 412-vertex
        collapse at t = 0.17)."""
        s = model.solver
        area_star = model.area()
        s.v_hist.x.array[:] = w
        div_w = s.scalar(s.history_divergence())
        b = model.scene["incompressibility.area_feedback"]
        if abs(area_n / model.area0 - 1.0) <= AREA_FEEDBACK_DEADBAND:
            b = 0.0
        return (div_w - (area_star - area_n) / dt_c
                + b * (model.area0 - area_n) / max(dt_c, model.scene["time.dt"])) / area_star

    def complete(self, model: Membrane, dt: float, load: Load, source: float,
                 at: tuple[int, float]) -> Solves:
        """The record of the step, and the row's fields of X^n: v^n, its tension, X^n's
        contact load and curvature."""
        h = self.history
        if h is None:
            solves = self.start.complete(model, dt, load, source, at)
            solves.start = True
            return solves
        p = self._pending
        s = model.solver
        s.v.x.array[:] = h.v
        s.lam.x.array[:] = h.lam
        model.contact_result = p.contact_n
        s.has_load = load is not None
        if load is not None:
            s.load.x.array[:] = np.asarray(load[0]).ravel()
        s.update_curvature()
        return Solves(load, source, v_euler=p.w_new, v_new=p.v_new, lam_new=p.lam_new)

    def advance(self, model: Membrane, dt: float, solves: Solves, at: tuple[int, float], *,
                tolerance: float = 0.0, hold_contact: bool = True) -> float | None:
        """X^{n+1} = X^n + dt w^{n+1}; with ``tolerance``, the error estimate."""
        if solves.start:
            return self.start.advance(model, dt, solves, at, tolerance=tolerance,
                                      hold_contact=hold_contact)
        s = model.solver
        x = model.mesh.geometry.x
        x_n = x.copy()
        s.v.x.array[:] = solves.v_euler
        s.move(dt)
        _refuse_inversions(model, x_n, at, dt, "the bdf2 update")
        if not tolerance:
            return None
        tick = time.perf_counter()
        try:
            return self._estimate(model, dt, x_n, tolerance)
        finally:
            s.timings["estimate"] += time.perf_counter() - tick

    def _estimate(self, model: Membrane, dt: float, x_n: np.ndarray, tolerance: float) -> float:
        """The energy defect of the step (the mesh holds X^{n+1}, and holds it again after)."""
        s = model.solver
        x = model.mesh.geometry.x
        h, p = self.history, self._pending
        x_c = x.copy()
        beta = self.beta(dt, h.dt)
        x[:] = x_n
        x[s.node_of_dof] += ((1.0 - beta) * dt * h.w).reshape(-1, 3)  # X^ = X* - beta dt w^n
        f_hat, load_hat = _energy_and_load(model, p.held)
        x[:] = x_c
        f_c, load_c = _energy_and_load(model, p.held)
        change = f_c - f_hat
        if load_c is not None:  # the contact force's work by the trapezoidal rule
            own = 3 * s.V.dofmap.index_map.size_local
            step = beta * dt * p.v_new[:own]
            local = 0.5 * float(np.dot(load_hat[:own] + load_c[:own], step))
            change -= model.comm.allreduce(local, op=MPI.SUM)
        work = beta * dt * p.power  # the energy the solve dissipates over beta dt
        noise = ENERGY_ROUNDOFF * max(abs(f_hat), abs(f_c), 1.0)
        if tolerance * abs(work) <= noise:
            return math.nan  # unresolved, as for model.energy_error
        return abs(change + work) / abs(work)

    def accepted(self, model: Membrane, dt: float, solves: Solves, x_prev: np.ndarray) -> None:
        s = model.solver
        if solves.start:  # w from the update; the row of t^{n+1} shows w
            x = model.mesh.geometry.x
            w = ((x - x_prev)[s.node_of_dof] / dt).ravel()
            self.history = History(w, w.copy(), s.lam.x.array.copy(), dt)
        else:
            self.history = History(solves.v_euler.copy(), solves.v_new.copy(),
                                   solves.lam_new.copy(), dt)
        self._pending = None
        self._rejections = 0

    def checkpoint(self, model: Membrane) -> dict[str, np.ndarray]:
        h = self.history
        if h is None:
            return {}
        s = model.solver
        nodes = len(model.mesh.geometry.x)
        out = {}
        for name, arr in (("w", h.w), ("v", h.v)):
            node = np.zeros((nodes, 3))
            node[s.node_of_dof] = arr.reshape(-1, 3)
            out[HISTORY + name] = gather_nodes(model.mesh, node)
        lam = np.zeros(nodes)
        lam[self._vertex_nodes(model)] = h.lam
        out[HISTORY + "lam"] = gather_nodes(model.mesh, lam)
        out[HISTORY + "dt"] = np.asarray(h.dt)
        return out

    def restore(self, model: Membrane, ck: dict) -> None:
        if HISTORY + "w" not in ck:
            self.history = None
            return
        s = model.solver
        w, v = (local_nodes(model.mesh, ck[HISTORY + k])[s.node_of_dof].ravel()
                for k in ("w", "v"))
        lam = local_nodes(model.mesh, ck[HISTORY + "lam"])[self._vertex_nodes(model)]
        self.history = History(w, v, lam, float(ck[HISTORY + "dt"]))

    @staticmethod
    def _vertex_nodes(model: Membrane) -> np.ndarray:
        """The geometry node of every tension (P1) dof, local with ghosts."""
        Q = model.solver.Q
        im = Q.dofmap.index_map
        out = np.zeros(im.size_local + im.num_ghosts, dtype=np.int64)
        out[Q.dofmap.list.ravel()] = geometry_dofmap(model.mesh)[:, :3].ravel()
        return out


def _refuse_inversions(model: Membrane, x_back: np.ndarray, at: tuple[int, float], dt: float,
                       what: str) -> None:
    """Stop the step (the nodes put back to ``x_back``) if the mesh has an inverted element."""
    ninv = model.inversion.count()
    if ninv:
        model.mesh.geometry.x[:] = x_back
        step, t = at
        raise RunFailure(step + 1, t + dt, f"{ninv} inverted element(s) after {what}; try a "
                                           "smaller time.dt", mesh_failure=True)


def _energy_and_load(model: Membrane, held) -> tuple[float, np.ndarray | None]:
    """E_b + E_p of the current shape and the contact force on it (of the subdivision and pairs
    ``held``; None without contact)."""
    s = model.solver
    s.update_curvature()
    e = s.energies()
    if model.contact is None:
        return e["E_b"] + e["E_p"], None
    res = model.contact.evaluate(hold=held)
    return e["E_b"] + e["E_p"], mcontact.load_vector(res.node_grad, s.node_of_dof)


def make_scheme(name: str, counters: Counters) -> Euler:
    """The scheme of ``time.scheme``."""
    if name == "euler":
        return Euler()
    if name == "extrapolated":
        return Extrapolated(counters)
    if name == "bdf2":
        return BDF2(counters)
    raise ValueError(f"unknown time.scheme {name!r}")

