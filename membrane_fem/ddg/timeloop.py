"""Scenes and the time loop of the DDG baseline: a scene dict (flat ``"a.b"`` keys or nested, as
in :mod:`membrane_fem.scene`) gives a mesh and a forward-Euler run, recorded as rows with the
FEM time-series column names (``timeseries.csv``)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from membrane_fem import spectral
from membrane_fem.ddg.model import DDGMembrane, Flow
from membrane_fem.scene import flatten
from meshes import shapes
from meshes.sphere import sphere_arrays

#: Columns of the DDG time series (the FEM time-series names where they apply).
COLUMNS = ["step", "t", "dt", "area", "volume", "E_b", "E_p", "D", "dE_b", "dE_p", "residual",
           "area_drift", "max_speed"]

#: Scene defaults used by :func:`run_scene` (flat keys, as in ``membrane_fem.scene``).
SCENE_DEFAULTS: dict[str, Any] = {
    "gamma": 0.0,
    "mesh.vertices": 800,
    "initial.kind": "sphere",
    "initial.l": 2,
    "initial.m": 0,
    "initial.amplitude": 0.01,
    "initial.seed": 0,
    "initial.lmax": 0,
    "time.dt": None,
    "time.t_end": None,
    "time.max_move": 0.0,
    "analysis.lmax": 0,
    "analysis.spectrum_lmax": 0,
    "ddg.tension": "face",
    "ddg.kappa_b": 1.0,
    "ddg.mu": 1.0,
    "ddg.dilatation": 0.0,
    "ddg.row_every": 1,
}

#: Forward-Euler stability constant: dt_max ~ STABILITY_C * h^4 with h the mean edge length
#: (measured 0.16-0.21 on the gmsh spheres at Gamma = 0, docs/ddg.md); run_scene's default dt
#: is half of it.
STABILITY_C = 0.16


def scene_mesh(scene: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """The P1 gmsh sphere of ``mesh.vertices`` with the scene's initial perturbation."""
    x, cells = sphere_arrays(int(scene["mesh.vertices"]), 1)
    kind = scene["initial.kind"]
    if kind == "mode":
        x = shapes.mode_perturbation(x, int(scene["initial.l"]), int(scene["initial.m"]),
                                     float(scene["initial.amplitude"]))
    elif kind == "noise":
        lmax = int(scene["initial.lmax"]) or shapes.resolution_lmax(len(x))
        x = shapes.noise_perturbation(x, lmax, float(scene["initial.amplitude"]),
                                      int(scene["initial.seed"]))
    elif kind != "sphere":
        raise ValueError(f"initial.kind must be sphere, mode or noise, got {kind!r}")
    return x, cells


def resolve_scene(scene: dict[str, Any]) -> dict[str, Any]:
    """Flatten a (possibly nested) scene dict and fill the DDG defaults."""
    s = dict(SCENE_DEFAULTS)
    s.update(flatten(scene))
    if s["time.t_end"] is None:
        raise ValueError("the scene needs time.t_end")
    return s


def run_scene(scene: dict[str, Any], out: str | Path | None = None, *,
              x: np.ndarray | None = None, cells: np.ndarray | None = None) -> list[dict]:
    """Run a scene with the DDG model; rows with the FEM time-series column names.

    Keys read (flat ``"a.b"`` or nested): gamma, mesh.vertices, initial.kind ("sphere" | "mode" |
    "noise"), initial.l, initial.m, initial.amplitude, initial.seed, initial.lmax, time.dt
    (default: half the measured forward-Euler limit, 0.08 h^4), time.t_end, time.max_move
    (> 0: step limiter), analysis.lmax, analysis.spectrum_lmax, ddg.tension ("face" | "vertex"),
    ddg.kappa_b, ddg.mu, ddg.dilatation, ddg.row_every (record every k-th step only, and the
    last; default 1).

    Args:
        scene: The scene dict.
        out: If given, a folder to write ``timeseries.csv`` into.
        x: Optional initial vertex positions (overrides the mesh built from the scene).
        cells: Their triangles (with ``x``).

    Returns:
        One row per step 0..N (the state at t and the solve made there): step, t, dt, area,
        volume, E_b, E_p, D, dE_b, dE_p, residual, area_drift, max_speed, and mode_amplitude
        for ``initial.kind = "mode"``, S_l for ``analysis.spectrum_lmax``, plus DDG extras
        max_div and solve_seconds.
    """
    s = resolve_scene(scene)
    if x is None:
        x, cells = scene_mesh(s)
    mem = DDGMembrane(x, cells, gamma=float(s["gamma"]), kappa_b=float(s["ddg.kappa_b"]),
                      mu=float(s["ddg.mu"]), tension=str(s["ddg.tension"]),
                      dilatation=float(s["ddg.dilatation"]))
    dt0 = s["time.dt"]
    if dt0 is None:
        dt0 = 0.5 * STABILITY_C * mem.mean_edge_length() ** 4
    dt0 = float(dt0)
    t_end = float(s["time.t_end"])
    max_move = float(s["time.max_move"])
    columns, lmax, slmax = _columns(s, mem.nverts)
    rows: list[dict] = []
    t, step = 0.0, 0
    tol = 1e-6 * dt0
    every = max(1, int(s["ddg.row_every"]))
    while True:
        flow = mem.velocity()
        if not np.all(np.isfinite(flow.v)):
            raise _blown_up(step, t, dt0)
        last = t >= t_end - tol
        if step % every and not last:
            _, dt = mem.step(min(dt0, t_end - t), max_move=max_move, flow=flow)
            t += dt
            step += 1
            continue
        row = _row(mem, flow, s, step, t, dt0, lmax, slmax)
        if not np.isfinite(row["E_b"]) or not np.isfinite(row["D"]):
            raise _blown_up(step, t, dt0)
        if last:
            rows.append(row)
            break
        _, dt = mem.step(min(dt0, t_end - t), max_move=max_move, flow=flow)
        row["dt"] = dt
        rows.append(row)
        t += dt
        step += 1
    if out is not None:
        write_timeseries(out, columns, rows)
    return rows


def _columns(s: dict[str, Any], nverts: int) -> tuple[list[str], int | None, int]:
    """The time-series columns of a resolved scene, the degree of the mode fit (None: no mode
    tracked) and the highest degree of the power spectrum (0: none)."""
    columns = list(COLUMNS)
    lmax = None
    if s["initial.kind"] == "mode":
        columns.append("mode_amplitude")
        lmax = int(s["analysis.lmax"]) or min(max(int(s["initial.l"]) + 4, 8),
                                              shapes.resolution_lmax(nverts))
    slmax = int(s["analysis.spectrum_lmax"])
    if slmax:
        columns += [f"S_{l}" for l in range(2, slmax + 1)]
    columns += ["max_div", "solve_seconds"]
    return columns, lmax, slmax


def _row(mem: DDGMembrane, flow: Flow, s: dict[str, Any], step: int, t: float, dt: float,
         lmax: int | None, slmax: int) -> dict[str, float]:
    """The time-series row of the current shape and the solve made on it (see
    :func:`_columns` for ``lmax`` and ``slmax``)."""
    row: dict[str, float] = {
        "step": step, "t": t, "dt": dt, "area": mem.area(), "volume": mem.volume(),
        "E_b": mem.bending_energy(), "E_p": mem.pressure_energy(), "D": flow.D,
        "dE_b": flow.dE_b, "dE_p": flow.dE_p, "residual": flow.residual,
        "max_speed": float(np.linalg.norm(flow.v, axis=1).max()),
        "max_div": flow.max_div, "solve_seconds": flow.seconds}
    row["area_drift"] = row["area"] / mem.area0 - 1.0
    if lmax is not None or slmax:
        c0 = mem.centroid()
    if lmax is not None:
        c = spectral.fit_coefficients(mem.x, c0, lmax)
        row["mode_amplitude"] = spectral.coefficient(c, int(s["initial.l"]), int(s["initial.m"]))
    if slmax:
        S = spectral.power_spectrum(spectral.fit_coefficients(mem.x, c0, slmax), slmax)
        row.update({f"S_{l}": float(S[l]) for l in range(2, slmax + 1)})
    return row


def _blown_up(step: int, t: float, dt: float) -> FloatingPointError:
    return FloatingPointError(f"DDG run blew up at step {step}, t = {t:.6g} "
                              f"(dt = {dt:.3g} above the explicit stability limit?)")


def write_timeseries(out: str | Path, columns: list[str], rows: list[dict]) -> None:
    """``out/timeseries.csv`` (the folder made if needed): the rows in ``columns``, NaN where a
    row has no value, floats written exactly (``repr``)."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "timeseries.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([repr(float(r.get(col, float("nan")))) for col in columns])
