"""The time loop (first-order, linearly implicit; docs/formulation.md, "Time stepping").

For n = 0, 1, ..., N (t^n = n dt):
  1. kappa^n   <- discrete Laplace-Beltrami of X^n               (exact bending variation)
  2. (v, lambda, kappa^{n+1}) <- Onsager saddle-point solve on X^n (rigid modes constrained)
  3. record t^n: area, volume, E_b, E_p, D, the power residual, quality, mode amplitude
  4. X^{n+1} = X^n + dt v^n  (Lagrangian update of every geometry node); check the new mesh.
A failed solve, non-finite values or an inverted element stop the run; the last good state X^n
is written to the shape series and ``status.json`` names the step and the cause.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from membrane_fem import _backend  # noqa: F401

import ufl
from dolfinx import fem

from meshes.check import MeshError
from membrane_fem import spectral
from membrane_fem.geometry import (InversionCheck, create_surface_mesh, min_quality,
                                   owned_vertex_positions)
from membrane_fem.log import get_logger
from membrane_fem.output import RunOutput
from membrane_fem.solver import MembraneSolver, SolveError

COLUMNS = ["step", "t", "dt", "area", "volume", "E_b", "E_p", "E_c", "D", "dE_b", "dE_p", "dE_c",
           "residual", "area_drift", "min_quality", "max_speed"]

log = get_logger()


class RunFailure(RuntimeError):
    """A run stopped by a failed solve, non-finite values or an inverted element."""

    def __init__(self, step: int, t: float, cause: str) -> None:
        super().__init__(f"step {step} (t = {t:.6g}): {cause}")
        self.step, self.t, self.cause = step, t, cause


def build_mesh(comm: MPI.Comm, scene: dict[str, Any]):
    """gmsh / file mesh and the initial shape on rank 0, distributed to all ranks."""
    from meshes import shapes
    from meshes.io import read_msh
    from meshes.sphere import sphere_arrays

    x = cells = None
    err = None
    order = scene["mesh.order"]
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
    mesh = create_surface_mesh(comm, x, cells, order)
    # The cell normals dolfinx uses must be the outward ones we checked on rank 0.
    X, n = ufl.SpatialCoordinate(mesh), ufl.CellNormal(mesh)
    vol = comm.allreduce(fem.assemble_scalar(fem.form(ufl.dot(X, n) / 3 * ufl.dx(domain=mesh))))
    if not vol > 0:
        raise MeshError(f"cell normals point inward after distribution (volume {vol:.3g})")
    return mesh


class Simulation:
    """One scene on one mesh: solver, observables, output."""

    def __init__(self, scene: dict[str, Any], comm: MPI.Comm = MPI.COMM_WORLD) -> None:
        self.scene = scene
        self.comm = comm
        self.mesh = build_mesh(comm, scene)
        self.dt = float(scene["time.dt"])
        self.nsteps = int(round(scene["time.t_end"] / self.dt))
        self.solver = MembraneSolver(
            self.mesh, gamma=scene["gamma"], dt=self.dt,
            curvature_degree=scene["bending.curvature_degree"],
            implicit=scene["bending.implicit"],
            quadrature_degree=scene["solver.quadrature_degree"])
        self.inversion = InversionCheck(self.mesh)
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
        self.spectrum_lmax = scene["analysis.spectrum_lmax"]
        if self.spectrum_lmax:
            self.columns += [f"S_{l}" for l in range(2, self.spectrum_lmax + 1)]
        self.area0 = None

    def centroid(self) -> np.ndarray:
        vol = self.solver.scalar(self.solver.vol_form)
        return np.array([self.solver.scalar(f) for f in self._moment]) / vol

    def mode_amplitude(self) -> float:
        pts = owned_vertex_positions(self.mesh)
        c = spectral.fit_coefficients(pts, self.centroid(), self.lmax, self.comm)
        return spectral.coefficient(c, self.scene["initial.l"], self.scene["initial.m"])

    def observe(self, step: int, t: float) -> dict[str, float]:
        s = self.solver
        row: dict[str, float] = {"step": step, "t": t, "dt": self.dt}
        row.update(s.energies())
        r = s.rates()
        if self.area0 is None:
            self.area0 = row["area"]
        own = s.V.dofmap.index_map.size_local
        speed = np.linalg.norm(s.v.x.array.reshape(-1, 3)[:own], axis=1)
        row.update({"E_c": 0.0, "D": r.D, "dE_b": r.dEb, "dE_p": r.dEp, "dE_c": r.dEc,
                    "residual": r.residual, "area_drift": row["area"] / self.area0 - 1.0,
                    "min_quality": min_quality(self.mesh),
                    "max_speed": self.comm.allreduce(float(speed.max(initial=0.0)),
                                                     op=MPI.MAX)})
        if self.track_mode:
            row["mode_amplitude"] = self.mode_amplitude()
        if self.spectrum_lmax:
            c = spectral.fit_coefficients(owned_vertex_positions(self.mesh), self.centroid(),
                                          self.spectrum_lmax, self.comm)
            S = spectral.power_spectrum(c, self.spectrum_lmax)
            row.update({f"S_{l}": float(S[l]) for l in range(2, self.spectrum_lmax + 1)})
        return row

    def run(self, out: Path | None = None, progress: bool = True) -> list[dict[str, float]]:
        """Run the scene; write to ``out`` if given. Returns the time-series rows."""
        writer = RunOutput(self.comm, out, self.scene, self.columns) if out else None
        shapes = None
        if out is not None and self.scene["output.shapes"]:
            shapes = ShapeWriter(self.solver, out / "shapes.bp")
        rows: list[dict[str, float]] = []
        bar = _progress(self.nsteps, progress and self.comm.rank == 0)
        t_wall = time.perf_counter()
        step, t = 0, 0.0
        last_frame = -1
        try:
            for step in range(self.nsteps + 1):
                t = step * self.dt
                try:
                    self.solver.solve()
                except SolveError as e:
                    raise RunFailure(step, t, str(e)) from e
                row = self.observe(step, t)
                bad = [k for k, v in row.items() if not math.isfinite(v)]
                if bad:
                    raise RunFailure(step, t, f"non-finite {', '.join(bad)}")
                rows.append(row)
                if writer:
                    writer.row(row)
                if shapes and (step % self.scene["output.every"] == 0 or step == self.nsteps):
                    shapes.write(t)
                    last_frame = step
                bar.update(1, row)
                if step == self.nsteps:
                    break
                x_prev = self.mesh.geometry.x.copy()
                self.solver.move(self.dt)
                finite = bool(np.all(np.isfinite(self.mesh.geometry.x)))
                if not self.comm.allreduce(finite, op=MPI.LAND):
                    self.mesh.geometry.x[:] = x_prev
                    raise RunFailure(step + 1, t + self.dt, "non-finite node positions")
                ninv = self.inversion.count()
                if ninv:
                    self.mesh.geometry.x[:] = x_prev
                    raise RunFailure(step + 1, t + self.dt,
                                     f"{ninv} inverted element(s) after the update; try a "
                                     "smaller time.dt or a finer mesh")
        except RunFailure as e:
            bar.close()
            log.error("run stopped at %s; last good state t = %.6g written", e, t)
            if shapes and last_frame != step:
                shapes.write(t)
            if writer:
                writer.status("failed", step=e.step, t=e.t, cause=e.cause,
                              last_good_t=t, rows=len(rows))
                writer.close()
            if shapes:
                shapes.close()
            raise
        bar.close()
        wall = time.perf_counter() - t_wall
        if writer:
            writer.status("finished", steps=self.nsteps, t_end=t, wall_seconds=wall,
                          rows=len(rows))
            writer.close()
        if shapes:
            shapes.close()
        log.info("finished %d steps to t = %.6g in %.1f s", self.nsteps, t, wall)
        return rows


class ShapeWriter:
    """VTX (ADIOS2 .bp) series of the moving shape with velocity, curvature and tension (P2)."""

    def __init__(self, solver: MembraneSolver, path: Path) -> None:
        from dolfinx.io import VTXMeshPolicy, VTXWriter

        self.solver = solver
        V = solver.V
        S = fem.functionspace(solver.mesh, ("Lagrange", 2))
        self.tension = fem.Function(S, name="tension")
        self.curvature = fem.Function(V, name="curvature_vector")
        self.velocity = solver.v
        self.writer = VTXWriter(solver.mesh.comm, str(path),
                                [self.velocity, self.curvature, self.tension],
                                engine="BP4", mesh_policy=VTXMeshPolicy.update)

    def write(self, t: float) -> None:
        self.tension.interpolate(self.solver.lam)
        self.curvature.interpolate(self.solver.kappa)
        self.writer.write(t)

    def close(self) -> None:
        self.writer.close()


class _progress:
    """A tqdm bar on rank 0 (no-op elsewhere or when disabled)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total + 1, unit="step", dynamic_ncols=True, mininterval=1.0)

    def update(self, n: int, row: dict[str, float]) -> None:
        if self.bar is not None:
            self.bar.update(n)
            self.bar.set_postfix(t=f"{row['t']:.4g}", E_b=f"{row['E_b']:.5g}",
                                 res=f"{row['residual']:.2e}", refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
