"""The time loop (first-order, linearly implicit; docs/formulation.md, "Time stepping").

For n = 0, 1, ..., N (t^n = n dt):
  1. f_c^n     <- tangent-point contact force on X^n (if enabled; membrane_fem/contact.py)
  2. kappa^n   <- discrete Laplace-Beltrami of X^n               (exact bending variation)
  3. (v, lambda, kappa^{n+1}) <- Onsager saddle-point solve on X^n with the load f_c^n
  4. record t^n: area, volume, E_b, E_p, E_c, D, the power budget, quality, mode amplitude;
     at written frames also the self-intersection count (frames.csv)
  5. X^{n+1} = X^n + dt v^n  (Lagrangian update of every geometry node); check the new mesh.
  6. with mesh.redistribute: move the nodes tangentially along the new surface toward
     equilateral cells (membrane_fem/redistribute.py); the shape is unchanged to interpolation
     accuracy. Quality is monitored every step (min_quality).
  7. with mesh.remesh_quality > 0: when the min quality falls below it, the state is
     checkpointed, the shape is given a new connectivity (membrane_fem/remesh.py) and the run
     goes on from that checkpoint (``run_scene``); a step-limiter stop for an element that would
     invert is handled the same way, from the last checkpoint.
A failed solve, non-finite values or an inverted element stop the run; the last good state X^n
is written to the shape series and ``status.json`` names the step and the cause.
"""

from __future__ import annotations

import collections
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from membrane_fem import _backend  # noqa: F401

# isort: split

import ufl
from dolfinx import fem

from membrane_fem import checkpoint, spectral
from membrane_fem import contact as mcontact
from membrane_fem.geometry import (
    InversionCheck,
    create_surface_mesh,
    equilateral_edge,
    gather_surface,
    geometry_order,
    mean_edge_length,
    min_quality,
    owned_vertex_positions,
)
from membrane_fem.intersect import self_intersections
from membrane_fem.log import get_logger
from membrane_fem.output import RunOutput, prepare_folder
from membrane_fem.redistribute import TangentialRedistribution
from membrane_fem.shapes_vtk import ShapeSeries
from membrane_fem.solver import MembraneSolver, SolveError
from meshes.check import MeshError

COLUMNS = ["step", "t", "dt", "area", "volume", "E_b", "E_p", "E_c", "D", "dE_b", "dE_p", "dE_c",
           "area_power", "residual", "area_drift", "min_quality", "max_speed"]

#: A warning is logged (once) when the minimum corner-triangle quality falls below this.
QUALITY_WARNING = 0.3
#: The area-drift feedback acts only on a relative drift above this: below it the correction
#: would mostly feed round-off (partition-dependent at 1e-15 / dt) back into the velocity.
AREA_FEEDBACK_DEADBAND = 1e-6
#: Round-off of the free energy F relative to max(|F|, 1), as the error control sees it: F of
#: one shape translated rigidly by 1e-9..3e-3 R (F is translation invariant) scatters by up to
#: 1.6e-14 relative (3230 vertices; docs/formulation.md); the estimate is unresolved below this.
ENERGY_ROUNDOFF = 1e-13

log = get_logger()

#: Set by a signal handler (membrane_fem.cli: SIGTERM, SIGINT); the time loop checks it once per
#: step on all ranks together, writes a checkpoint of the step just completed and stops.
STOP_REQUESTED: dict[str, int | None] = {"signal": None}


def request_stop(signum: int) -> None:
    """Ask the running time loop to stop cleanly after the current step."""
    STOP_REQUESTED["signal"] = signum


class RunFailure(RuntimeError):
    """A run stopped by a failed solve, non-finite values or an inverted element.

    ``mesh_failure`` marks a stop that a new connectivity may cure (an element would invert).
    """

    def __init__(self, step: int, t: float, cause: str, mesh_failure: bool = False) -> None:
        super().__init__(f"step {step} (t = {t:.6g}): {cause}")
        self.step, self.t, self.cause = step, t, cause
        self.mesh_failure = mesh_failure


class RemeshRequested(Exception):
    """The mesh quality fell below ``mesh.remesh_quality``; the state of ``step`` is in the
    checkpoint, which :func:`remesh_checkpoint` replaces by a remeshed one."""

    def __init__(self, step: int, t: float, quality: float) -> None:
        super().__init__(f"step {step} (t = {t:.6g}): min quality {quality:.3g}")
        self.step, self.t, self.quality = step, t, quality


def build_mesh(comm: MPI.Comm, scene: dict[str, Any]):
    """gmsh / file mesh and the initial shape on rank 0, distributed to all ranks."""
    from meshes import shapes
    from meshes.io import read_msh
    from meshes.sphere import sphere_arrays

    x = cells = None
    err = None
    order = scene["mesh.order"]
    if not scene["mesh.file"] and scene["mesh.vertices"] >= LARGE_MESH:
        announce_large_mesh(comm, scene["mesh.vertices"], scene["solver.lagged_lu"])
    if comm.rank == 0:
        try:
            if scene["mesh.file"]:
                x, cells, order = read_msh(scene["mesh.file"])
            else:
                x, cells = sphere_arrays(scene["mesh.vertices"], order)
            kind = scene["initial.kind"]
            nverts = len(np.unique(cells[:, :3]))
            if kind == "mode":
                x = shapes.mode_perturbation(x, scene["initial.l"], scene["initial.m"],
                                             scene["initial.amplitude"])
            elif kind == "noise":
                lmax = scene["initial.lmax"] or shapes.resolution_lmax(nverts)
                x = shapes.noise_perturbation(x, lmax, scene["initial.amplitude"],
                                              scene["initial.seed"])
        except MeshError as e:
            err = str(e)
    err, order = comm.bcast((err, order), root=0)
    if err:
        raise MeshError(err)
    return distribute_mesh(comm, x, cells, order)


#: Meshes from this many vertices on log their cost before meshing (gmsh takes minutes there).
LARGE_MESH = 20_000
#: The measured cost of one fresh-LU step on one rank at 50 000 vertices
#: (docs/benchmarks/bench_scaling.json): seconds, peak GiB; time grows as n^1.44 (12 208 to
#: 50 000 vertices, same file), memory is scaled as the LU fill of a surface mesh, n log n.
STEP_COST_50K = (163.0, 15.7)


def step_cost(vertices: int) -> tuple[float, float]:
    """Estimated seconds and GiB (one rank, fresh LU) of one step on ``vertices`` vertices."""
    r = vertices / 50_000
    seconds = STEP_COST_50K[0] * r**1.44
    gib = STEP_COST_50K[1] * r * math.log(vertices) / math.log(50_000)
    return seconds, gib


def announce_large_mesh(comm: MPI.Comm, vertices: int, lagged: bool) -> None:
    """Log a large mesh's size and estimated cost per step, and warn if it may not fit."""
    seconds, gib = step_cost(vertices)
    log.info("meshing a sphere of %d vertices; estimated per step on one rank with a fresh "
             "LU: %.0f s and %.1f GiB%s", vertices, seconds, gib,
             " (solver.lagged_lu: the factorisation is reused, most steps cost a few solves)"
             if lagged else "")
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        return
    if gib > 0.8 * total:
        log.warning("the estimated %.1f GiB per rank exceed 80%% of this machine's %.1f GiB: "
                    "the factorisation may not fit in memory", gib, total)


def distribute_mesh(comm: MPI.Comm, x: np.ndarray | None, cells: np.ndarray | None,
                    order: int):
    """Distribute rank-0 arrays and check that dolfinx's cell normals point outward."""
    mesh = create_surface_mesh(comm, x, cells, order)
    # The cell normals dolfinx uses must be the outward ones we checked on rank 0.
    X, n = ufl.SpatialCoordinate(mesh), ufl.CellNormal(mesh)
    vol = comm.allreduce(fem.assemble_scalar(fem.form(ufl.dot(X, n) / 3 * ufl.dx(domain=mesh))))
    if not vol > 0:
        raise MeshError(f"cell normals point inward after distribution (volume {vol:.3g})")
    return mesh


class Simulation:
    """One scene on one mesh: solver, observables, output."""

    def __init__(self, scene: dict[str, Any], comm: MPI.Comm = MPI.COMM_WORLD,
                 resume: dict[str, Any] | None = None) -> None:
        self.scene = scene
        self.comm = comm
        self.resume = resume
        if resume is None:
            self.mesh = build_mesh(comm, scene)
        else:  # the shape of the checkpoint, on any number of ranks
            self.mesh = distribute_mesh(comm, resume["x"], resume["cells"], int(resume["order"]))
        self.dt = float(scene["time.dt"])  # nominal step; the limiter may shorten steps
        self.t_end = float(scene["time.t_end"])
        self.nsteps = int(round(self.t_end / self.dt))  # at the nominal step
        self.solver = MembraneSolver(
            self.mesh, gamma=scene["gamma"], dt=self.dt,
            curvature_degree=scene["bending.curvature_degree"],
            implicit=scene["bending.implicit"],
            quadrature_degree=scene["solver.quadrature_degree"],
            lagged=scene["solver.lagged_lu"],
            refactor_iterations=scene["solver.refactor_iterations"],
            assembly=scene["solver.assembly"])
        self.inversion = InversionCheck(self.mesh)
        ninv = self.inversion.count()
        if ninv:
            raise MeshError(f"the initial shape has {ninv} inverted or degenerate element(s): "
                            "initial.amplitude is too large for this mesh (or the mesh file is "
                            "folded)")
        X = ufl.SpatialCoordinate(self.mesh)
        n = ufl.CellNormal(self.mesh)
        dx = self.solver.dx
        self._moment = [fem.form(0.5 * X[i] * X[i] * n[i] * dx) for i in range(3)]
        self.track_mode = scene["initial.kind"] == "mode"
        self.columns = list(COLUMNS)
        if self.track_mode:
            self.columns.append("mode_amplitude")
            nverts = self.mesh.topology.index_map(0).size_global
            from meshes.shapes import resolution_lmax

            self.lmax = scene["analysis.lmax"] or min(max(scene["initial.l"] + 4, 8),
                                                      resolution_lmax(nverts))
        if scene["time.tolerance"]:
            self.columns.append("step_error")
        self.spectrum_lmax = scene["analysis.spectrum_lmax"]
        if self.spectrum_lmax:
            self.columns += [f"S_{l}" for l in range(2, self.spectrum_lmax + 1)]
        self.contact = None
        self.contact_energy = 0.0
        self.contact_result: mcontact.ContactResult | None = None
        self.contact_implicit = False
        if scene["contact.enabled"]:
            params = contact_params(scene, mean_edge_length(self.mesh))
            self.contact = mcontact.TangentPointContact(self.mesh, params)
            self.contact_implicit = scene["contact.implicit"]
            if self.contact_implicit:
                self.contact.set_node_rows(self.solver.node_rows())
            self.columns += ["contact_flagged", "contact_pressure"]
            log.info("contact: xi = %.4g, gap = %.4g, cutoff = %.4g, depth = %d, flag force "
                     "per area %.4g", params.xi, scene["contact.gap"], params.cutoff,
                     params.depth, params.flag_pressure)
        if not scene["time.max_move"]:
            move = 0.2 * mean_edge_length(self.mesh)
            if scene["contact.enabled"]:
                move = min(move, 0.25 * scene["contact.gap"])
            scene["time.max_move"] = move
        self.redistribution = None
        if scene["mesh.redistribute"]:
            self.redistribution = TangentialRedistribution(
                self.mesh, strength=scene["mesh.redistribute_strength"])
            self.columns.append("redistribution_move")
            if scene["mesh.redistribute_energy"]:
                self.columns.append("redistribution_dE_b")
        self.redistribution_move = 0.0
        self.redistribution_dEb = 0.0
        self.redistribution_rejected = 0
        self.redistribution_undone = 0
        # the remesh target is fixed once, from the mesh the run started with
        self.remesh_h = float(scene["mesh.remesh_edge"]) or (
            float(resume["remesh_h"]) if resume is not None and "remesh_h" in resume
            else equilateral_edge(self.mesh))
        self.remeshes = int(resume["remeshes"]) if resume is not None and "remeshes" in resume \
            else 0
        self.extrapolation_rejected = 0
        self.steps_rejected = 0  # by the error control (time.tolerance)
        self.steps_unresolved = 0  # accepted with an estimate below round-off (ENERGY_ROUNDOFF)
        self.stopped_at_contact = False  # time.stop_at_contact ended the run
        self.stopped_at_neck = False  # time.stop_at_neck ended the run
        self.necks: dict[str, list[float]] = {"t": [], "r_neck": [], "h": []}  # per frame
        self.t_contact: float | None = None  # first step with a flagged face
        self.step_error = 0.0
        self._quality_warned = False
        self.area0 = None
        self.solves = 0

    def contact_load(self, hold: mcontact.ContactSet | None = None
                     ) -> tuple[np.ndarray, Any] | None:
        """Step 1: the contact force on the current shape as a load, and with
        ``contact.implicit`` its stiffness (None without contact); with ``hold``, of that
        subdivision and those pairs instead of detected afresh."""
        if self.contact is None:
            return None
        res = self.contact.evaluate(hold=hold)
        self.contact_result = res
        stiffness = None
        if self.contact_implicit:
            tick = time.perf_counter()
            stiffness = self.contact.stiffness()
            self.solver.timings["contact"] += time.perf_counter() - tick
        self.solver.timings["contact"] += res.seconds
        return mcontact.load_vector(res.node_grad, self.solver.node_of_dof), stiffness

    def centroid(self) -> np.ndarray:
        vol = self.solver.scalar(self.solver.vol_form)
        return np.array([self.solver.scalar(f) for f in self._moment]) / vol

    def mode_amplitude(self) -> float:
        pts = owned_vertex_positions(self.mesh)
        c = spectral.fit_coefficients(pts, self.centroid(), self.lmax, self.comm)
        return spectral.coefficient(c, self.scene["initial.l"], self.scene["initial.m"])

    def max_speed(self) -> float:
        s = self.solver
        own = s.V.dofmap.index_map.size_local
        speed = np.linalg.norm(s.v.x.array.reshape(-1, 3)[:own], axis=1)
        return self.comm.allreduce(float(speed.max(initial=0.0)), op=MPI.MAX)

    def solve_step(self, step: int, t: float, dt: float) -> float:
        """Steps 1-3: contact load and Onsager solve at X^n; returns the step length used.

        With ``time.adaptive``, a step whose largest node displacement ``dt max|v|`` would exceed
        ``time.max_move``, or whose update would invert an element, is solved again with a
        shorter ``dt`` (the linearly implicit bending term depends on ``dt``). The run stops
        below ``time.dt_min``.
        """
        load = self._step_load = self.contact_load()
        max_move, dt_min = self.scene["time.max_move"], self.scene["time.dt_min"]
        for _ in range(20):
            self._solve(step, t, dt, load)
            if not self.scene["time.adaptive"]:
                return dt
            move = dt * self.max_speed()
            if move <= max_move * (1.0 + 1e-9):
                ninv = self._trial_inversions(dt)
                if not ninv:
                    return dt
                why = f"{ninv} element(s) would invert"
                dt = 0.25 * dt
            else:
                why = f"speed {move / dt:.3g}"
                dt = 0.9 * dt * max_move / move
            if dt < dt_min:
                if why.endswith("invert"):
                    hint = ("the mesh is too distorted for the motion" +
                            ("" if self.redistribution else "; try mesh.redistribute = true"))
                else:
                    hint = "the shape is moving too fast for the mesh"
                    if step == 0:  # e.g. the mesh-scale modes of the initial noise
                        hint += "; if this is a start-up transient, lower time.dt_min"
                raise RunFailure(step, t, f"the step limiter needs dt = {dt:.3g} < time.dt_min "
                                          f"= {dt_min:.3g} ({why}); {hint}",
                                 mesh_failure=why.endswith("invert"))
        raise RunFailure(step, t, "the step limiter did not settle in 20 solves")

    def _solve(self, step: int, t: float, dt: float, load: tuple[np.ndarray, Any] | None,
               source: float | None = None) -> None:
        """One Onsager solve on the current geometry with step ``dt`` (it enters the implicit
        bending term). The area-drift feedback source is that of a step ``dt`` from the current
        area unless ``source`` is given (the half-step solves of the extrapolated scheme keep
        the source of their full step, so the Euler and two-half-step shapes receive the same
        area correction and the error estimate does not see it)."""
        if source is None:
            area = self.solver.scalar(self.solver.area_form)
            if self.area0 is None:
                self.area0 = area
            beta = self.scene["incompressibility.area_feedback"]
            if abs(area / self.area0 - 1.0) <= AREA_FEEDBACK_DEADBAND:
                beta = 0.0
            # area-drift feedback: div_G v = s returns the total area to A_0 over this step
            source = beta * (self.area0 - area) / (area * dt)
        self.solver.set_dt(dt)
        self.solver.area_source.value = self._source = source
        self.solves += 1
        try:
            self.solver.solve(*(load or ()))
        except SolveError as e:
            raise RunFailure(step, t, str(e)) from e

    def richardson_at_start(self, step: int, t: float, dt: float) -> None:
        """``time.scheme = "extrapolated"``: the first half-step solve at X^n, and the
        Richardson-extrapolated velocity v_R = 2 v(X^n; dt/2) - v(X^n; dt) for the row.

        v_R is the instantaneous Onsager velocity at X^n to O(dt^2) (each linearly implicit solve
        differs from it at O(dt)), so the power budget written for the step (D, dE_b, ... at X^n
        along v_R) closes to O(dt^2); the tension and the applied load are combined alike.
        """
        s = self.solver
        ve, le = s.v.x.array.copy(), s.lam.x.array.copy()
        fe, has_load = s.load.x.array.copy(), s.has_load
        # the contact load of X^n again, and the area source of the full step
        self._solve(step, t, 0.5 * dt, self._step_load, source=self._source)
        self._v_half = s.v.x.array.copy()
        self._v_euler = ve
        s.v.x.array[:] = 2.0 * self._v_half - ve
        s.lam.x.array[:] = 2.0 * s.lam.x.array - le
        if has_load:
            s.load.x.array[:] = 2.0 * s.load.x.array - fe

    def advance(self, step: int, t: float, dt: float) -> None:
        """Step 5: X^{n+1} from X^n and the step's solve (``solver.v`` at X^n with ``dt``).

        ``time.scheme = "euler"``: X^{n+1} = X^n + dt v^n. ``"extrapolated"``: two half steps
        (the first from the solve of :meth:`richardson_at_start`, the second with its own
        contact load and solve at X_{1/2}) and Richardson extrapolation,
        X^{n+1} = 2 X_{1/2,1/2} - X_{euler}, second order in dt; if the extrapolated shape
        would invert an element, the two-half-step shape is kept instead.
        """
        if self.scene["time.scheme"] == "euler":
            self.solver.move(dt)
            return
        x = self.mesh.geometry.x
        v = self.solver.v.x.array
        x0 = x.copy()
        held = None
        if self.scene["time.tolerance"]:
            # kappa is that of X^n after the solves, and E_c that of the step's load, which
            # solve_step evaluated at X^n (the contact module's last evaluation: held() is its)
            f0 = self.free_energy(curvature=False, contact=self.contact_result)
            held = self.contact.held() if self.contact is not None else None
        v[:] = self._v_euler
        self.solver.move(dt)
        x_euler = x.copy()
        x[:] = x0
        v[:] = self._v_half
        self.solver.move(0.5 * dt)
        # time.hold_contact: the second half step's force with X^n's subdivision and pairs, so
        # that the force is continuous within the step (docs/formulation.md, "The second half
        # step's force is held too"); without time.tolerance nothing is held
        hold = held if self.scene["time.hold_contact"] else None
        self._solve(step, t, 0.5 * dt, self.contact_load(hold=hold), source=self._source)
        self.solver.move(0.5 * dt)
        x_half = x.copy()
        if self.scene["time.tolerance"]:
            self.step_error = self._energy_error(f0, x_euler, x_half, held)
        x[:] = 2.0 * x_half - x_euler
        if self.inversion.count():
            x[:] = x_half
            self.extrapolation_rejected += 1
            ninv = self.inversion.count()
            if ninv:
                x[:] = x0
                raise RunFailure(step + 1, t + dt, f"{ninv} inverted element(s) after the two "
                                                   "half steps; try a smaller time.dt",
                                 mesh_failure=True)

    def free_energy(self, curvature: bool = True, hold: mcontact.ContactSet | None = None,
                    contact: mcontact.ContactResult | None = None) -> float:
        """E_b + E_p + E_c of the current shape (the curvature is updated first unless
        ``curvature`` is False; E_c with the subdivision and pairs ``hold`` if given, or taken
        from ``contact``, an evaluation already made at this shape)."""
        s = self.solver
        if curvature:
            s.update_curvature()
        e = s.energies()
        f = e["E_b"] + e["E_p"]
        if self.contact is not None:
            f += (contact or self.contact.evaluate(hold=hold)).energy
        return f

    def _energy_error(self, f0: float, x_euler: np.ndarray, x_half: np.ndarray,
                      held: mcontact.ContactSet | None = None) -> float:
        """Error estimate of a step: the free energies F = E_b + E_p + E_c of the Euler and
        the two-half-step shapes, |F_E - F_H| / |F_H - F^n|.

        E_c of both shapes is evaluated with the contact model of X^n (``held``: its
        subdivision and its pairs within r_c). With the cutoff and the subdivision detected
        afresh, E_c jumps by a pair's whole energy when one of the two shapes has a pair
        across r_c that the other has not. That jump does not shrink with dt, so the estimate
        would grow like 1/dt and drive dt to ``time.dt_min`` (measured: Gamma = 1.5, 800
        vertices, t = 0.375, 158 000 pairs; docs/performance.md). Held, E_c is smooth within
        the step and the estimate measures the time error only.

        The free energy's decrement over a step is the energy dissipated in it, so this is the
        relative error of the step's dissipation. Unlike a node-displacement norm it does not
        follow mesh-scale modes, which relax stiffly (each linearly implicit solve damps them
        whatever dt) but dominate the largest node displacement: measured on the 412-vertex
        collapse, a displacement-based estimate kept dt shrinking to 1e-5 at err ~ 0.05.

        Returns NaN when the step's energy change is too small for the estimate to resolve the
        tolerance (``time.tolerance * |F_H - F^n|`` at most :data:`ENERGY_ROUNDOFF` relative to
        F): at noise amplitudes A <~ 1e-6 the energy changes are O(A^2) relative, a few ulps
        of F, and the ratio is quantised round-off. Such a step is accepted and the next one
        goes back toward ``time.dt`` (:meth:`next_dt`), as fixed steps would.
        """
        x = self.mesh.geometry.x
        x_now = x.copy()
        x[:] = x_euler
        f_e = self.free_energy(hold=held)
        x[:] = x_half
        f_h = self.free_energy(hold=held)
        x[:] = x_now
        drop = abs(f_h - f0)
        noise = ENERGY_ROUNDOFF * max(abs(f0), abs(f_e), abs(f_h), 1.0)
        if self.scene["time.tolerance"] * drop <= noise:
            return math.nan  # unresolved: an error of tol * drop would be round-off
        return abs(f_e - f_h) / drop

    def trial_advance(self, step: int, t: float, dt: float) -> np.ndarray | None:
        """``time.tolerance``: :meth:`advance` as a trial. Returns X^{n+1} if the step's error
        estimate is within the tolerance (None if not); X^n and the solver's fields of X^n
        (v, lambda, curvature, load: what the row and the frame of step n show) are restored
        either way."""
        s = self.solver
        fields = [s.v, s.lam, s.kappa, s.kappa_new, s.load]
        saved = [f.x.array.copy() for f in fields]
        state = (s.has_load, s._H, s.mu_rigid, float(s.dt_c.value),
                 float(s.area_source.value), self.contact_result)
        x0 = self.mesh.geometry.x.copy()
        try:
            self.advance(step, t, dt)
            x_next = self.mesh.geometry.x.copy()
        except RunFailure:  # inverted even after the two half steps: a shorter step
            self.step_error, x_next = math.inf, None
        self.mesh.geometry.x[:] = x0
        for f, a in zip(fields, saved, strict=True):
            f.x.array[:] = a
        (s.has_load, s._H, s.mu_rigid, dt_c, source, self.contact_result) = state
        s.dt_c.value, s.area_source.value = dt_c, source
        if math.isnan(self.step_error):  # unresolved (round-off): accepted
            self.steps_unresolved += 1
            return x_next
        return x_next if self.step_error <= self.scene["time.tolerance"] else None

    def next_dt(self, dt: float, max_speed: float) -> float:
        """The trial length of the next step after an accepted step of length ``dt``.

        Back toward the nominal step (at most x1.5 per step), or with ``time.tolerance`` the
        step the error estimate asks for (err, the relative error of the step's energy change,
        is O(dt), so dt_new = 0.9 dt tol / err, within [dt / 5, 1.5 dt]), never above
        ``time.dt_max``; with the limiter, within the move limit at the current speed (so that
        re-solves are rare).
        """
        tol = self.scene["time.tolerance"]
        grow = 1.5
        if tol:
            err = self.step_error
            if math.isnan(err):  # unresolved: the nominal step, as fixed steps (from below at
                grow = min(1.5, self.dt / dt)  # most x1.5 per step)
            else:
                grow = 1.5 if err == 0.0 else min(1.5, max(0.2, 0.9 * tol / err))
        dt = min(self.scene["time.dt_max"], grow * dt)
        if not tol:  # fixed steps: the nominal step, or shorter where the limiter needs it
            dt = min(dt, self.dt)
        if self.scene["time.adaptive"] and max_speed > 0:
            dt = min(dt, 0.95 * self.scene["time.max_move"] / max_speed)
        return self.on_grid(dt) if tol else dt

    def on_grid(self, dt: float) -> float:
        """``dt`` rounded down to the geometric grid time.dt 2^(k/8) (steps 9% apart).

        The controller's proposals are smooth functions of the state, and the error estimate
        (a ratio of energy differences) carries the partition's round-off amplified ~1e7;
        on the grid every partition takes the very same steps (unless a proposal falls within
        ~1e-8 of a grid point)."""
        k = math.floor(8.0 * math.log2(dt / self.dt) + 1e-9)
        return self.dt * 2.0 ** (k / 8.0)

    def _trial_inversions(self, dt: float) -> int:
        """Inverted elements after a trial update X + dt v (the positions are restored)."""
        x_prev = self.mesh.geometry.x.copy()
        self.solver.move(dt)
        ninv = self.inversion.count()
        self.mesh.geometry.x[:] = x_prev
        return ninv

    def redistribute(self, x_step: np.ndarray, dissipated: float) -> None:
        """Step 6: one tangential redistribution pass (kept only if no element inverts).

        With fixed steps a pass applies ``mesh.redistribute_strength`` (omega) of its
        correction: a step is nominal, or shortened by the move limit to a node displacement
        near ``time.max_move``. With ``time.tolerance`` a step can be far shorter, and a full
        pass per step would be a mesh motion of its own, faster than the flow (the loops and
        the injected bending energy of docs/robustness.md, "Redistribution under
        error-controlled steps" and "Redistribution in slow contact"). So there the whole
        pass, vertex and edge nodes, is scaled by min(1, move / time.max_move), move the
        step's largest node displacement (``x_step``: the nodes before the step): the mesh is
        corrected per unit of the flow's displacement, which is what distorts it. A step that
        moves nothing skips the pass.

        A tangential motion leaves every energy of the continuous surface unchanged, so what a
        pass changes in E_b is discretisation error moved about (docs/robustness.md, "An energy
        gate for redistribution"). With ``mesh.redistribute_energy`` = eta > 0 a pass with
        |Delta E_b| > eta ``dissipated`` (D^n dt of the step just taken) is undone; the pass's
        Delta E_b is written as ``redistribution_dE_b`` whether kept or not (0 where no pass
        was made).
        """
        self.redistribution_move = 0.0
        self.redistribution_dEb = 0.0
        if self.redistribution is None:
            return
        tick = time.perf_counter()
        x_prev = self.mesh.geometry.x.copy()
        fraction = 1.0
        if self.scene["time.tolerance"]:
            n = self.mesh.geometry.index_map().size_local
            local = float(np.max(np.linalg.norm(x_prev[:n] - x_step[:n], axis=1), initial=0.0))
            move = self.comm.allreduce(local, op=MPI.MAX)
            fraction = min(1.0, move / self.scene["time.max_move"])
            if fraction <= 0.0:
                return
        eta = self.scene["mesh.redistribute_energy"]
        if eta:
            e_before = self.bending_energy()
        res = self.redistribution.apply(fraction=fraction)
        # this happens in tight folds (docs/robustness.md: Gamma = 1, 800 vertices, t > 0.47)
        if self.inversion.count():
            self.mesh.geometry.x[:] = x_prev
            self.redistribution_rejected += 1
        else:
            self.redistribution_move = res.max_move
            if eta:
                self.redistribution_dEb = self.bending_energy() - e_before
                if abs(self.redistribution_dEb) > eta * dissipated:
                    self.mesh.geometry.x[:] = x_prev
                    self.redistribution_move = 0.0
                    self.redistribution_undone += 1
        self.solver.timings["redistribute"] += time.perf_counter() - tick

    def bending_energy(self) -> float:
        """E_b of the current geometry (its curvature update is reused by the next solve)."""
        self.solver.update_curvature()
        return self.solver.scalar(self.solver.Eb_form)

    def observe(self, step: int, t: float, dt: float) -> dict[str, float]:
        s = self.solver
        row: dict[str, float] = {"step": step, "t": t, "dt": dt}
        row.update(s.energies())
        r = s.rates()
        if self.area0 is None:
            self.area0 = row["area"]
        if self.contact_result is not None:
            row.update({"E_c": self.contact_result.energy,
                        "contact_flagged": self.contact_result.nflagged,
                        "contact_pressure": self.contact_result.max_pressure})
        row.setdefault("E_c", 0.0)
        row.update({"D": r.D, "dE_b": r.dEb, "dE_p": r.dEp, "dE_c": r.dEc,
                    "area_power": r.area_power,
                    "residual": r.residual, "area_drift": row["area"] / self.area0 - 1.0,
                    "min_quality": min_quality(self.mesh), "max_speed": self.max_speed()})
        if self.redistribution is not None:
            row["redistribution_move"] = self.redistribution_move
            if self.scene["mesh.redistribute_energy"]:
                row["redistribution_dE_b"] = self.redistribution_dEb
        if row["min_quality"] < QUALITY_WARNING and not self._quality_warned:
            log.warning("step %d (t = %.6g): minimum element quality %.3f is below %.2g%s", step,
                        t, row["min_quality"], QUALITY_WARNING,
                        "" if self.redistribution else "; try mesh.redistribute = true")
            self._quality_warned = True
        if self.track_mode:
            row["mode_amplitude"] = self.mode_amplitude()
        if self.spectrum_lmax:
            c = spectral.fit_coefficients(owned_vertex_positions(self.mesh), self.centroid(),
                                          self.spectrum_lmax, self.comm)
            S = spectral.power_spectrum(c, self.spectrum_lmax)
            row.update({f"S_{l}": float(S[l]) for l in range(2, self.spectrum_lmax + 1)})
        return row

    def _restore_necks(self, out: Path, nframes: int) -> None:
        """On a resume (and so after a remesh), the neck series and the first-contact time of
        the frames and rows already written, so ``time.stop_at_neck`` sees the whole run."""
        from membrane_fem import analysis

        data = None
        if self.comm.rank == 0:
            necks = analysis.neck_series(out, frames=nframes)
            ts = analysis.read_timeseries(out)
            hit = np.flatnonzero(ts.get("contact_flagged", np.zeros(0)) > 0)
            data = ({k: list(map(float, necks[k])) for k in ("t", "r_neck", "h")},
                    float(ts["t"][hit[0]]) if len(hit) else None)
        self.necks, self.t_contact = self.comm.bcast(data, root=0)

    def frame(self, writer: RunOutput | None, step: int, t: float):
        """Per-frame diagnostics: self-intersection count (frames.csv), surface snapshot (npz).

        ``frames/NNNN.npz`` holds the node coordinates ``x`` and P2 cells in input numbering
        (partition-independent; the points and cells of ``shapes/NNNN.vtu``), for analysis
        with numpy alone.
        """
        n = -1
        surface = None
        want_npz = writer is not None and self.scene["output.snapshots"]
        stop_at_neck = self.scene["time.stop_at_neck"]
        if self.scene["analysis.intersections"] or want_npz or stop_at_neck:
            x, cells = surface = gather_surface(self.mesh)
            if self.comm.rank == 0 and want_npz:
                folder = writer.folder / "frames"
                folder.mkdir(exist_ok=True)
                np.savez_compressed(folder / f"{writer.nframes:04d}.npz", x=x, cells=cells,
                                    t=t, step=step)
        if self.scene["analysis.intersections"]:
            n = len(self_intersections(x, cells)) if self.comm.rank == 0 else 0
            n = self.comm.bcast(n, root=0)
            self.max_intersections = max(self.max_intersections, n)
            if n and self.contact is not None and not self._warned:
                log.warning("step %d (t = %.6g): the surface intersects itself (%d triangle "
                            "pairs) despite contact; try a larger contact.gap or depth", step,
                            t, n)
                self._warned = True
        if stop_at_neck:  # the t_f detector of docs/analysis.md on this frame
            neck = None
            if self.comm.rank == 0:
                from membrane_fem import analysis

                neck = analysis.frame_neck(x, cells)
            r_neck, h = self.comm.bcast(neck, root=0)
            for key, value in (("t", t), ("r_neck", r_neck), ("h", h)):
                self.necks[key].append(value)
        if writer:
            writer.frame(step, t, n)
        return surface  # (x, cells) on rank 0 if gathered, for the checkpoint

    def run(self, out: Path | None = None, progress: bool = True,
            overwrite: bool = False) -> list[dict[str, float]]:
        """Run the scene; write to ``out`` if given. Returns the time-series rows.

        A new run needs ``out`` new or empty; ``overwrite`` replaces an earlier run folder
        (never a folder with files of other origin, the working directory or home:
        :func:`membrane_fem.output.prepare_folder`). A resumed simulation continues in its
        own folder.
        """
        ck = self.resume
        if out is not None and ck is None:
            out = prepare_folder(self.comm, out, overwrite)
        writer = RunOutput(self.comm, out, self.scene, self.columns, resume=ck) if out else None
        self.max_intersections, self._warned = 0, False
        step, t, dt = 0, 0.0, self.dt
        segment, wall_before = 0, 0.0
        if ck is not None:  # step k is solved again; its row and frame are already written
            step, t, dt = int(ck["step"]), float(ck["t"]), float(ck["dt_trial"])
            if not self.scene["time.tolerance"]:  # fixed steps: a resume may shorten time.dt
                dt = min(dt, self.dt)
            self.area0, self.solves = float(ck["area0"]), int(ck["solves"])
            self.max_intersections = int(ck["max_intersections"])
            # the time loop's wall time before this segment (remesh restarts and resumes add up;
            # a checkpoint from before session 18 has none)
            wall_before = float(ck["wall"]) if "wall" in ck else 0.0
            segment = int(ck["segment"]) + 1  # the resumes so far (remesh restarts included)
            log.info("resuming at step %d, t = %.6g (resume %d)", step, t, segment)
        if ck is not None and out is not None and self.scene["time.stop_at_neck"]:
            self._restore_necks(out, writer.nframes if writer else 0)
        shapes = None
        if writer is not None and self.scene["output.shapes"]:
            shapes = ShapeSeries(self.solver, folder=out, keep=writer.nframes)
        rows: list[dict[str, float]] = []
        bar = _progress(self.t_end, progress and self.comm.rank == 0)
        t_wall = time.perf_counter()
        last_frame = -1
        resumed_step = step if ck is not None else -1
        last_checkpoint = {"step": step, "t": t} if ck is not None else None
        tol = 1e-9 * self.dt
        # time.stall_steps: the times of the last N + 1 steps (a run whose last N steps together
        # advanced t by less than time.dt / 1000 has stalled; docs/robustness.md)
        stall = self.scene["time.stall_steps"]
        recent: collections.deque[float] = collections.deque([t], maxlen=stall + 1)
        try:
            while True:
                final = self.t_end - t <= tol
                dt_trial = dt if final else min(dt, self.t_end - t)
                dt = self.solve_step(step, t, dt_trial)
                if self.scene["time.scheme"] == "extrapolated":
                    self.richardson_at_start(step, t, dt)
                row = self.observe(step, t, dt)
                bad = [k for k, v in row.items() if not math.isfinite(v)]
                if bad:
                    raise RunFailure(step, t, f"non-finite {', '.join(bad)}")
                if self.t_contact is None and row.get("contact_flagged", 0.0) > 0:
                    self.t_contact = t
                if (self.scene["time.stop_at_contact"] and not final
                        and row.get("contact_flagged", 0.0) > 0):
                    final = self.stopped_at_contact = True  # t_b reached: this row is the last
                x_next = None
                if self.scene["time.tolerance"] and not final:
                    x_next = self.trial_advance(step, t, dt)
                    if x_next is None:  # rejected: the same step again, shorter
                        self.steps_rejected += 1
                        dt = self.on_grid(dt * max(0.2, min(0.9, 0.9 * self.scene[
                            "time.tolerance"] / self.step_error)))
                        if dt < self.scene["time.dt_min"]:
                            hint = "lower time.dt_min to follow it, or raise time.tolerance"
                            raise RunFailure(step, t, f"the error control needs dt = {dt:.3g} "
                                                      f"< time.dt_min = "
                                                      f"{self.scene['time.dt_min']:.3g}; {hint}")
                        continue
                    row["step_error"] = self.step_error
                rows.append(row)
                if writer and step != resumed_step:
                    writer.row(row)
                frame_step = step % self.scene["output.every"] == 0 or final
                surface = None
                if shapes and frame_step and step != resumed_step:
                    shapes.write(frame=writer.nframes, t=t)
                    last_frame = step
                    surface = self.frame(writer, step, t)
                    # folding comes after the collapse: the stop waits for first contact
                    if (self.scene["time.stop_at_neck"] and not final
                            and (self.contact is None or self.t_contact is not None)):
                        from membrane_fem import analysis

                        necks = {k: np.array(v) for k, v in self.necks.items()}
                        if analysis.folding_time(necks, after=self.t_contact) is not None:
                            log.info("step %d (t = %.6g): neck radius %.4g <= mesh resolution "
                                     "%.4g: t_f reached", step, t, necks["r_neck"][-1],
                                     necks["h"][-1])
                            final = self.stopped_at_neck = True
                stop = self.comm.allreduce(STOP_REQUESTED["signal"] is not None, op=MPI.LOR)
                remesh = (writer is not None and 0.0 < row["min_quality"]
                          < self.scene["mesh.remesh_quality"] and step != resumed_step
                          and not final)
                if writer and (frame_step or stop or remesh) and self.scene["output.checkpoints"]:
                    checkpoint.write(out, self.mesh, surface=surface, state={
                        "step": step, "t": t, "dt_trial": dt_trial, "area0": self.area0,
                        "solves": self.solves, "max_intersections": self.max_intersections,
                        "rows": writer.nrows, "frames": writer.nframes, "segment": segment,
                        "order": geometry_order(self.mesh), "remesh_h": self.remesh_h,
                        "remeshes": self.remeshes,
                        "wall": wall_before + time.perf_counter() - t_wall})
                    last_checkpoint = {"step": step, "t": t}
                bar.update(t, row)
                if stop:  # every rank here together, X^n and its row complete
                    raise KeyboardInterrupt(f"signal {STOP_REQUESTED['signal']}")
                if remesh and last_checkpoint and last_checkpoint["step"] == step:
                    raise RemeshRequested(step, t, row["min_quality"])
                if final:
                    break
                if step + 1 > self.scene["time.max_steps"]:
                    raise RunFailure(step, t, f"time.max_steps = {self.scene['time.max_steps']} "
                                              "reached before time.t_end")
                x_prev = self.mesh.geometry.x.copy()
                if x_next is not None:
                    self.mesh.geometry.x[:] = x_next
                else:
                    self.advance(step, t, dt)
                finite = bool(np.all(np.isfinite(self.mesh.geometry.x)))
                if not self.comm.allreduce(finite, op=MPI.LAND):
                    self.mesh.geometry.x[:] = x_prev
                    raise RunFailure(step + 1, t + dt, "non-finite node positions")
                # with the limiter, solve_step has already tested this very update (and
                # advance tests the extrapolated one)
                ninv = (0 if self.scene["time.adaptive"] or self.scene["time.scheme"] != "euler"
                        else self.inversion.count())
                if ninv:
                    self.mesh.geometry.x[:] = x_prev
                    raise RunFailure(step + 1, t + dt,
                                     f"{ninv} inverted element(s) after the update; try a "
                                     "smaller time.dt or a finer mesh", mesh_failure=True)
                self.redistribute(x_prev, row["D"] * dt)
                step += 1
                # t^n = n dt exactly while the nominal step is used (no round-off drift)
                t = step * self.dt if dt == self.dt and t == (step - 1) * self.dt else t + dt
                if self.t_end - t < tol:
                    t = self.t_end
                recent.append(t)
                if stall and len(recent) == stall + 1 and recent[-1] - recent[0] < 1e-3 * self.dt:
                    raise RunFailure(step, t, f"stalled: the last {stall} steps advanced t by "
                                              f"{recent[-1] - recent[0]:.3g} < time.dt / 1000 "
                                              f"(last dt {dt:.3g}); see docs/robustness.md, "
                                              "\"A controller stalled on a contact switch\"")
                dt = self.next_dt(dt, row["max_speed"])
        except RunFailure as e:
            bar.close()
            log.error("run stopped at %s; last good state t = %.6g written", e, t)
            if shapes and last_frame != step:
                shapes.write(frame=writer.nframes, t=t)
                self.frame(writer, step, t)
            if writer:
                writer.status("failed", step=e.step, t=e.t, cause=e.cause,
                              last_good_t=t, rows=writer.nrows)
                writer.close()
            raise
        except RemeshRequested as e:  # the checkpoint of this very step was just written
            bar.close()
            log.info("step %d (t = %.6g): min quality %.3g < mesh.remesh_quality = %.3g: "
                     "remeshing", e.step, e.t, e.quality, self.scene["mesh.remesh_quality"])
            if writer:
                writer.status("remeshing", step=e.step, t=e.t, rows=writer.nrows)
                writer.close()
            raise
        except KeyboardInterrupt:  # SIGTERM/SIGINT via request_stop: a checkpoint of this
            bar.close()            # very step was just written (a bare Ctrl-C elsewhere: the
            ck_step = last_checkpoint["step"] if last_checkpoint else None  # last one stands)
            log.error("run interrupted at step %d (t = %.6g); resume from the checkpoint of "
                      "step %s with --resume %s", step, t, ck_step, out)
            if writer:
                writer.status("interrupted", step=step, t=t, checkpoint_step=ck_step,
                              checkpoint_t=last_checkpoint["t"] if last_checkpoint else None,
                              rows=writer.nrows)
                writer.close()
            raise
        bar.close()
        wall = wall_before + time.perf_counter() - t_wall
        if writer:
            writer.status("finished", steps=step, t_end=t, wall_seconds=wall,
                          rows=writer.nrows, solves=self.solves,
                          max_self_intersections=self.max_intersections,
                          redistribution_rejected=self.redistribution_rejected,
                          redistribution_undone=self.redistribution_undone,
                          extrapolation_rejected=self.extrapolation_rejected,
                          steps_rejected=self.steps_rejected,
                          steps_unresolved=self.steps_unresolved,
                          stopped_at_contact=self.stopped_at_contact,
                          stopped_at_neck=self.stopped_at_neck, remeshes=self.remeshes,
                          timings=dict(self.solver.timings),
                          linear_solver=dict(self.solver.stats))
            writer.close()
        log.info("finished %d steps to t = %.6g in %.1f s", step, t, wall)
        return rows


def from_checkpoint(folder: Path, overrides: dict[str, Any] | None = None,
                    comm: MPI.Comm = MPI.COMM_WORLD) -> tuple[Simulation, int, float]:
    """The simulation of a run folder at its checkpoint, for studies that step it by hand
    (scripts/contact_jumps.py, scripts/redistribution_energy.py): the stored scene with
    ``overrides`` (any keys; this is not a resume, nothing is written), and the checkpoint's
    step and time."""
    from membrane_fem import scene as sc

    scene = sc.load(Path(folder) / "scene.toml", overrides or {})
    ck = checkpoint.read(Path(folder), comm)
    sim = Simulation(scene, comm, resume=ck)
    sim.area0 = float(ck["area0"])  # the area-drift feedback's reference, as a resume sets it
    return sim, int(ck["step"]), float(ck["t"])


def run_scene(sim: Simulation, out: Path | None, progress: bool = True,
              max_remeshes: int = 1000) -> Simulation:
    """``sim.run(out)``, remeshing whenever the run asks for it (``mesh.remesh_quality``).

    A :class:`RemeshRequested` (quality below the threshold; the checkpoint is of that step) or
    a step-limiter stop for an element that would invert (the last checkpoint, at most
    ``output.every`` steps back) replaces the checkpoint by a remeshed one
    (:func:`membrane_fem.remesh.remesh_checkpoint`) and resumes from it: the time series goes on
    in the same folder, and so does the shape series. A mesh failure that comes back
    before the next checkpoint after a remesh stops the run as before.

    Returns:
        The simulation of the last mesh.
    """
    from membrane_fem.remesh import remesh_checkpoint

    comm = sim.comm
    last = -1  # step of the last remeshed checkpoint
    while True:
        try:
            sim.run(out, progress=progress)
            return sim
        except RemeshRequested as e:
            at = e.step
        except RunFailure as e:
            if not (e.mesh_failure and sim.scene["mesh.remesh_quality"] > 0 and out is not None
                    and sim.scene["output.checkpoints"]):
                raise
            at = int(checkpoint.read(out, comm)["step"])
            if at <= last:
                raise
            log.info("remeshing the checkpoint of step %d to get past the stop", at)
        if sim.remeshes >= max_remeshes:
            raise RunFailure(at, float("nan"), f"{max_remeshes} remeshes reached")
        result = remesh_checkpoint(out, comm, h=sim.remesh_h)
        log.info("remesh %d at step %d: %d -> %d vertices (h = %.4g), min quality %.3f -> "
                 "%.3f, %d straight edge(s), area %+.2e, volume %+.2e (relative), "
                 "self-intersecting pairs %d -> %d",
                 sim.remeshes + 1, at, result.vertices_before, result.vertices_after, result.h,
                 result.quality_before, result.quality_after, result.straightened,
                 result.area_after / result.area_before - 1.0,
                 result.volume_after / result.volume_before - 1.0,
                 result.intersections_before, result.intersections_after)
        if result.quality_after <= sim.scene["mesh.remesh_quality"]:
            raise RunFailure(at, float("nan"), f"remeshing reached min quality "
                                               f"{result.quality_after:.3g} only, not above "
                                               f"mesh.remesh_quality")
        last = at
        try:
            sim = Simulation(sim.scene, comm, resume=checkpoint.read(out, comm))
        except MeshError as e:  # put the state before the remesh back: it is the last good one
            if comm.rank == 0:
                os.replace(out / "checkpoint.pre_remesh.npz", out / checkpoint.NAME)
            comm.barrier()
            raise RunFailure(at, float("nan"), f"the remeshed shape was refused ({e}); the "
                                               "checkpoint before the remesh is restored") from e


#: Automatic contact cutoff in units of the rest gap (paper's mesh: 2.25 x 0.067 R = 0.15 R).
CUTOFF_PER_GAP = 2.25


def contact_params(scene: dict[str, Any], edge: float) -> mcontact.ContactParams:
    """Contact parameters of a scene; fills the automatic gap, xi and flag distance in place.

    Args:
        scene: The resolved scene (``contact.*`` keys); updated with the values used.
        edge: Mean edge length of the mesh (units R).
    """
    alpha, alpha_detect = 4.0, 3.0
    depth = scene["contact.depth"]
    if not scene["contact.gap"]:
        gap = 2.0 * edge / 2**depth
        if scene["contact.cutoff"] and gap > scene["contact.cutoff"] / 2:
            raise ValueError(
                f"the mesh is too coarse for contact.cutoff = {scene['contact.cutoff']} at "
                f"contact.depth = {depth}: the automatic gap (two subdivided point spacings, "
                f"{gap:.3g}) exceeds half the cutoff; raise contact.depth or contact.cutoff "
                "(0: automatic), or set contact.gap")
        scene["contact.gap"] = gap
    if not scene["contact.cutoff"]:
        # the truncation follows the contact length scale: the pair count per point stays
        # bounded under refinement (cost ~ N log N); 2.25 gap = the paper's 0.15 R on its mesh
        scene["contact.cutoff"] = CUTOFF_PER_GAP * scene["contact.gap"]
    if not scene["contact.flag_distance"]:
        scene["contact.flag_distance"] = 2.0 * edge
    if not scene["contact.xi"]:
        from forms.pressure import pressure_jump

        scene["contact.xi"] = mcontact.xi_for_gap(pressure_jump(scene["gamma"]), alpha,
                                                  scene["contact.gap"])
    xi = scene["contact.xi"]
    return mcontact.ContactParams(
        xi=xi, cutoff=scene["contact.cutoff"], alpha=alpha, alpha_detect=alpha_detect,
        depth=depth,
        flag_pressure=mcontact.flat_sheet_pressure(xi, alpha_detect,
                                                   scene["contact.flag_distance"]))


class _progress:
    """A tqdm bar on rank 0 (no-op elsewhere or when disabled)."""

    def __init__(self, t_end: float, enabled: bool) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=t_end, unit="t_c", dynamic_ncols=True, mininterval=1.0,
                            bar_format="{l_bar}{bar}| t = {n:.4g}/{total:.4g} [{elapsed}<"
                                       "{remaining}{postfix}]")

    def update(self, t: float, row: dict[str, float]) -> None:
        if self.bar is not None:
            self.bar.n = t
            self.bar.set_postfix(step=int(row["step"]), dt=f"{row['dt']:.3g}",
                                 E_b=f"{row['E_b']:.5g}", res=f"{row['residual']:.2e}",
                                 refresh=False)
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
