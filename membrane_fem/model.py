"""The membrane as a physical system: its mesh, the Onsager solver, self-contact, tangential
redistribution and the observables of a time-series row (Mem3DG's ``System``; the time loop
that drives it is membrane_fem/integrator.py).

One object per mesh: a remesh builds a new one on the new connectivity, passing on the
counters and the area-drift reference. The shape X^n is the mesh's geometry nodes; the schemes
(membrane_fem/schemes.py) move them.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np
from mpi4py import MPI

from membrane_fem import _backend  # noqa: F401

# isort: split

import ufl
from dolfinx import fem

from membrane_fem import contact as mcontact
from membrane_fem import spectral
from membrane_fem.build import contact_params
from membrane_fem.geometry import (
    InversionCheck,
    mean_edge_length,
    min_quality,
    owned_vertex_positions,
)
from membrane_fem.log import get_logger
from membrane_fem.redistribute import TangentialRedistribution
from membrane_fem.solver import MembraneSolver, SolveError
from membrane_fem.state import Counters, RunFailure
from meshes.check import MeshError
from meshes.shapes import resolution_lmax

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

#: A contact load: the load vector and, with contact.implicit, its stiffness (None: no contact).
Load = tuple[np.ndarray, Any] | None

log = get_logger()


@dataclasses.dataclass
class Fields:
    """The solver's fields of one shape (what its row and frame show), to be put back after a
    trial step."""

    arrays: list[np.ndarray]
    rest: tuple


class Membrane:
    """One shape on one mesh: the solver of the instantaneous Onsager problem, contact,
    redistribution and observables.

    Args:
        scene: The resolved scene; the automatic ``time.max_move`` and ``contact.*`` values
            are filled in on the first build.
        mesh: The distributed P2 surface mesh (membrane_fem.build).
        counters: The run's counters (solves, redistribution passes); shared with the run.
        area0: The total area the area-drift feedback returns to (None: the first solve's).
        volume0: The initial volume V_0 of the solute law [p](V) (None: this shape's).
    """

    def __init__(self, scene: dict[str, Any], mesh, *, counters: Counters | None = None,
                 area0: float | None = None, volume0: float | None = None) -> None:
        self.scene = scene
        self.mesh = mesh
        self.comm = mesh.comm
        self.counters = counters if counters is not None else Counters()
        self.dt = float(scene["time.dt"])  # nominal step; the limiter may shorten steps
        self.solver = MembraneSolver(
            self.mesh, gamma=scene["gamma"], dt=self.dt,
            curvature_degree=scene["bending.curvature_degree"],
            implicit=scene["bending.implicit"],
            quadrature_degree=scene["solver.quadrature_degree"],
            linear=scene["solver.linear"],
            refactor_iterations=scene["solver.refactor_iterations"],
            assembly=scene["solver.assembly"],
            reduced_volume=scene["osmotic.reduced_volume"],
            permeability=scene["membrane.permeability"],
            implicit_pressure=scene["osmotic.implicit"])
        self.inversion = InversionCheck(self.mesh)
        ninv = self.inversion.count()
        if ninv:
            raise MeshError(f"the initial shape has {ninv} inverted or degenerate element(s): "
                            "initial.amplitude is too large for this mesh (or the mesh file is "
                            "folded)")
        if self.solver.reduced_volume:
            self.solver.volume0 = (volume0 if volume0 is not None
                                   else self.solver.scalar(self.solver.vol_form))
        X = ufl.SpatialCoordinate(self.mesh)
        n = ufl.CellNormal(self.mesh)
        dx = self.solver.dx
        self._moment = [fem.form(0.5 * X[i] * X[i] * n[i] * dx) for i in range(3)]
        self.track_mode = scene["initial.kind"] == "mode"
        self.columns = list(COLUMNS)
        if self.track_mode:
            self.columns.append("mode_amplitude")
            nverts = self.mesh.topology.index_map(0).size_global
            self.lmax = scene["analysis.lmax"] or min(max(scene["initial.l"] + 4, 8),
                                                      resolution_lmax(nverts))
        if self.solver.reduced_volume:
            self.columns.append("pressure_jump")
        if self.solver.Dh_form is not None:
            self.columns.append("D_hydraulic")
        if scene["time.tolerance"]:
            self.columns.append("step_error")
        self.spectrum_lmax = scene["analysis.spectrum_lmax"]
        if self.spectrum_lmax:
            self.columns += [f"S_{l}" for l in range(2, self.spectrum_lmax + 1)]
        self.contact = None
        self.contact_result: mcontact.ContactResult | None = None
        self.contact_implicit = False
        if scene["contact.enabled"]:
            params = contact_params(scene, mean_edge_length(self.mesh))
            self.contact = mcontact.TangentPointContact(self.mesh, params)
            self.contact_implicit = scene["contact.implicit"]
            if self.contact_implicit:
                self.contact.set_node_rows(self.solver.node_rows())
            self.columns += ["contact_flagged", "contact_pressure"]
            log.info("contact: xi = %.4g, gap = %.4g, cutoff = %.4g, taper = %.3g, depth = %d, "
                     "flag force per area %.4g", params.xi, scene["contact.gap"], params.cutoff,
                     params.taper, params.depth, params.flag_pressure)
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
        self._quality_warned = False
        #: the total area the area-drift feedback returns to (set at the first solve)
        self.area0 = area0

    def contact_load(self, hold: mcontact.ContactSet | None = None, stiffness: bool = True
                     ) -> tuple[np.ndarray, Any] | None:
        """Step 1: the contact force on the current shape as a load, and with
        ``contact.implicit`` its stiffness unless ``stiffness`` is False (None without
        contact); with ``hold``, of that subdivision and those pairs instead of detected
        afresh."""
        if self.contact is None:
            return None
        res = self.contact.evaluate(hold=hold)
        self.contact_result = res
        matrix = None
        if self.contact_implicit and stiffness:
            tick = time.perf_counter()
            matrix = self.contact.stiffness()
            self.solver.timings["contact"] += time.perf_counter() - tick
        self.solver.timings["contact"] += res.seconds
        return mcontact.load_vector(res.node_grad, self.solver.node_of_dof), matrix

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

    def solve(self, dt: float, load: Load, *, at: tuple[int, float],
              source: float | None = None, history: np.ndarray | None = None) -> float:
        """One Onsager solve on the current geometry with step ``dt`` (it enters the implicit
        bending term). The area-drift feedback source is that of a step ``dt`` from the current
        area unless ``source`` is given (the half-step solves of the extrapolated scheme keep
        the source of their full step, so the Euler and two-half-step shapes receive the same
        area correction and the error estimate does not see it). ``at``: the step and time, for
        the message of a failed solve. ``history``: the solver's history velocity (the new
        position is X + dt (v - history); the BDF2 scheme). Returns the source used."""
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
        self.solver.area_source.value = source
        self.counters.solves += 1
        try:
            self.solver.solve(*(load or (None, None)), history=history)
        except SolveError as e:
            raise RunFailure(*at, str(e)) from e
        return source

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

    def energy_error(self, f0: float, x_euler: np.ndarray, x_half: np.ndarray, tolerance: float,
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
        goes back toward ``time.dt`` (:meth:`StepController.next_dt`), as fixed steps would.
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
        if tolerance * drop <= noise:
            return math.nan  # unresolved: an error of tol * drop would be round-off
        return abs(f_e - f_h) / drop

    def trial_inversions(self, dt: float) -> int:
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
            self.counters.redistribution_rejected += 1
        else:
            self.redistribution_move = res.max_move
            if eta:
                self.redistribution_dEb = self.bending_energy() - e_before
                if abs(self.redistribution_dEb) > eta * dissipated:
                    self.mesh.geometry.x[:] = x_prev
                    self.redistribution_move = 0.0
                    self.counters.redistribution_undone += 1
        self.solver.timings["redistribute"] += time.perf_counter() - tick

    def bending_energy(self) -> float:
        """E_b of the current geometry (its curvature update is reused by the next solve)."""
        self.solver.update_curvature()
        return self.solver.scalar(self.solver.Eb_form)

    def observe(self, step: int, t: float, dt: float) -> dict[str, float]:
        """The time-series row of the current shape and its solve (step ``dt``)."""
        s = self.solver
        row: dict[str, float] = {"step": step, "t": t, "dt": dt}
        row.update(s.energies())
        s.update_pressure()  # [p] of this shape (a scheme may have solved at another)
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
        if s.reduced_volume:
            row["pressure_jump"] = float(s.p.value)
        if s.Dh_form is not None:
            row["D_hydraulic"] = r.D_h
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

    @property
    def volume0(self) -> float | None:
        """V_0 of the solute law (None without solute)."""
        return self.solver.volume0

    def area(self) -> float:
        """Total area of the current shape."""
        return self.solver.scalar(self.solver.area_form)

    def positions(self) -> np.ndarray:
        """A copy of the geometry nodes (local, with ghosts)."""
        return self.mesh.geometry.x.copy()

    def set_positions(self, x: np.ndarray) -> None:
        """Put the geometry nodes ``x`` (from :meth:`positions`) back."""
        self.mesh.geometry.x[:] = x

    def save_fields(self) -> Fields:
        """The solver's fields of the current shape (velocity, tension, curvature, load and
        the solver's step data), for :meth:`restore_fields` after a trial step."""
        s = self.solver
        fields = [s.v, s.lam, s.kappa, s.kappa_new, s.load]
        return Fields([f.x.array.copy() for f in fields],
                      (s.has_load, s._H, s.mu_rigid, float(s.dt_c.value),
                       float(s.area_source.value), self.contact_result))

    def restore_fields(self, saved: Fields) -> None:
        s = self.solver
        for f, a in zip([s.v, s.lam, s.kappa, s.kappa_new, s.load], saved.arrays, strict=True):
            f.x.array[:] = a
        (s.has_load, s._H, s.mu_rigid, dt_c, source, self.contact_result) = saved.rest
        s.dt_c.value, s.area_source.value = dt_c, source

    def finite(self) -> bool:
        """Whether every geometry node is finite on every rank."""
        return self.comm.allreduce(bool(np.all(np.isfinite(self.mesh.geometry.x))), op=MPI.LAND)
