"""Bending energy and bending force: Mem3DG (pymem3dg) against the DDG baseline, same P1 meshes.

Both codes get the same vertex and face arrays and are timed in the same run:

* Mem3DG (``pymem3dg``, Zhu, Lee & Rangamani 2022): ``Geometry(faces, vertices)``, a ``System``
  with bending modulus K_b = 1 and H0 = 0 (per vertex K_b = Kb + Kbc * phi, H0 = H0c * phi with
  the protein density phi = 1: ``Kb = 0, Kbc = 1, H0c = 0``, Mem3DG's advice), one
  evaluation = ``setInputVertexPositions``, ``updateConfigurations``,
  ``computeConservativeForcing``, ``computeTotalEnergy`` and reading
  ``Energy.spontaneousCurvatureEnergy`` and ``Forces.getSpontaneousCurvatureForceVec()``
  (:class:`membrane_fem.bench.mem3dg_bending.Mem3DGBending`).
* Ours: :class:`membrane_fem.ddg.DDGMembrane` (``bending_energy`` and ``bending_gradient``); for
  the spheroids also the FEM energy (:func:`membrane_fem.bench.spheroid.fem_energy` on the P2
  mesh of the same size, curvature degrees 1 and 2).

Conventions: ours is E_b = kappa_b int H^2 dA with H = (k1 + k2)/2 (sphere: 4 pi); Mem3DG's is
2 K_b sum_i A_i (H~_i/A_i - H0)^2 (sphere: 8 pi), so with K_b = kappa_b = 1 ours = Mem3DG / 2, and
the same factor applies to the forces. Mem3DG's force is minus its energy gradient (it subtracts
every variation term in ``System::computeGeometricForces``; checked here by a central finite
difference of its own energy), so the comparison is F_Mem3DG / 2 against -dE_b/dX of the DDG.

Meshes: the gmsh unit spheres of ``membrane_fem.ddg.scene_mesh`` (P1), the oblate and prolate
spheroids of :mod:`membrane_fem.bench.spheroid` (the sphere mesh scaled by (a, a, c); reference
energy by its 1-D quadrature), and one buckled shape: the stored frame
``docs/benchmarks/shapes/buckled_800_t0.2.npz`` (else the newest frame of a local collapse run),
P1 from the corner nodes of its P2 cells; without a frame, a sphere with an l = 4, m = 0 mode
of amplitude 0.2. Wall times: best of 3 of one energy + force evaluation (mesh and object
construction not counted).
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import os
import platform
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from membrane_fem import ddg
from membrane_fem.bench import spheroid
from membrane_fem.bench.common import best_of
from membrane_fem.bench.mem3dg_bending import KAPPA_B, MEM3DG_FACTOR, Mem3DGBending
from meshes.sphere import sphere_arrays

ROOT = Path(__file__).resolve().parents[2]
MESHES = [412, 800, 1600, 3230]
# the buckled shape: a saved frame of the 800-vertex Gamma = 1 collapse at t = 0.2 (fixed
# dt = 1.2e-3, docs/performance.md), then the newest frame of a local run
FRAME_GLOBS = ["docs/benchmarks/shapes/buckled_800_t0.2.npz",
               "results/adapt/fixed_800/frames/*.npz", "docs/benchmarks/*/frames/*.npz"]
#: Fallback buckled shape: sphere + amplitude * Y_lm (real orthonormal).
FALLBACK_MODE = {"l": 4, "m": 0, "amplitude": 0.2}


@dataclass
class Case:
    """One P1 mesh to compare on."""

    name: str
    shape: str
    x: np.ndarray
    cells: np.ndarray
    reference: float | None = None
    fem_mesh: tuple[np.ndarray, np.ndarray] | None = None  # P2 (x, cells) for the FEM energy
    info: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------------- meshes
def p1_from_frame(path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Vertex nodes and corner triangles of a saved P2 frame (``x``, ``cells`` (F, 6))."""
    with np.load(path) as d:
        x, cells = np.asarray(d["x"], dtype=float), np.asarray(d["cells"], dtype=np.int64)
        meta = {"frame": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path),
                "t": float(d["t"]) if "t" in d.files else None,
                "step": int(d["step"]) if "step" in d.files else None}
    corners = cells[:, :3]
    used = np.unique(corners)
    remap = -np.ones(len(x), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return x[used][:, :3].copy(), remap[corners], meta


def latest_frame() -> Path | None:
    """The last readable frame of a collapse run (None if there is none)."""
    for pattern in FRAME_GLOBS:
        for path in sorted(ROOT.glob(pattern), reverse=True):
            try:
                with np.load(path) as d:
                    if "x" in d.files and "cells" in d.files and d["cells"].shape[1] == 6:
                        return path
            except (OSError, ValueError, EOFError):  # e.g. a frame being written right now
                continue
    return None


def sphere_case_mesh(vertices: int, mode: dict[str, Any] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The DDG's P1 gmsh sphere (``ddg.scene_mesh``), optionally with a Y_lm perturbation."""
    scene: dict[str, Any] = dict(ddg.SCENE_DEFAULTS)
    scene["mesh.vertices"] = vertices
    if mode is not None:
        scene.update({"initial.kind": "mode", "initial.l": mode["l"], "initial.m": mode["m"],
                      "initial.amplitude": mode["amplitude"]})
    return ddg.scene_mesh(scene)


def build_cases(sizes: list[int], frame: Path | None, fem: bool) -> list[Case]:
    """Spheres and spheroids for every size in ``sizes``, then the buckled shape."""
    cases: list[Case] = []
    for n in sizes:
        x1, c1 = sphere_case_mesh(n)
        x2c2 = sphere_arrays(n, 2) if fem else None
        cases.append(Case(f"sphere_{n}", "sphere", x1, c1, reference=4.0 * math.pi))
        for shape, (a, c) in spheroid.SHAPES.items():
            s = np.array([a, a, c])
            p2 = (x2c2[0] * s, x2c2[1]) if x2c2 is not None else None
            cases.append(Case(f"{shape}_{n}", shape, x1 * s, c1,
                              reference=float(spheroid.reference(a, c)), fem_mesh=p2,
                              info={"a": a, "c": c}))
    if frame is not None:
        x, c, meta = p1_from_frame(frame)
        cases.append(Case("buckled_frame", "buckled", x, c, info=meta))
    else:
        x, c = sphere_case_mesh(MESHES[1], FALLBACK_MODE)
        cases.append(Case(f"sphere_l4_{MESHES[1]}", "sphere+Y40", x, c,
                          info={"mode": FALLBACK_MODE, "base_vertices": MESHES[1]}))
    return cases


# ---------------------------------------------------------------------- evaluators
def ddg_evaluate(mem: Any, x: np.ndarray) -> tuple[float, np.ndarray]:
    """(E_b, dE_b/dX) of the DDG baseline at ``x`` (assigning x drops its cached geometry)."""
    mem.x = x
    return mem.bending_energy(), mem.bending_gradient()


def fd_slope(energy: Callable[[np.ndarray], float], x: np.ndarray, d: np.ndarray,
             h: float) -> float:
    """Central difference (E(x + h d) - E(x - h d)) / 2h."""
    return (energy(x + h * d) - energy(x - h * d)) / (2.0 * h)


def rel(a: float, b: float) -> float:
    """a / b - 1."""
    return a / b - 1.0


# ---------------------------------------------------------------------- one mesh
def compare(case: Case, fem: bool, seed: int = 0) -> dict[str, Any]:
    """All numbers for one mesh."""
    mem = ddg.DDGMembrane(case.x, case.cells, gamma=0.0, kappa_b=KAPPA_B)
    x, cells = mem.x.copy(), mem.cells  # cells as the DDG uses them (outward)
    m3 = Mem3DGBending(x, cells)

    (e_m3_native, f_m3), t_m3 = best_of(lambda: m3.evaluate(x))
    (e_ddg, g_ddg), t_ddg = best_of(lambda: ddg_evaluate(mem, x))
    e_m3 = e_m3_native / MEM3DG_FACTOR
    f_m3_conv = f_m3 / MEM3DG_FACTOR  # force in our units; should be -g_ddg

    ht_m3, a_m3 = m3.curvature()
    ht_ddg, a_ddg = mem.mean_curvature()

    gnorm = float(np.linalg.norm(g_ddg))
    diff = f_m3_conv + g_ddg
    cosine = float(np.vdot(f_m3, -g_ddg) / (np.linalg.norm(f_m3) * gnorm))

    # sign convention, checked on each code's own energy: directional derivative along d
    rng = np.random.default_rng(seed)
    d = rng.standard_normal(x.shape)
    d /= np.linalg.norm(d, axis=1).max()
    h = 1e-5 * mem.mean_edge_length()
    slope_m3 = fd_slope(lambda y: m3.evaluate(y)[0], x, d, h)
    slope_ddg = fd_slope(lambda y: ddg_evaluate(mem, y)[0], x, d, h)
    m3.evaluate(x)
    ddg_evaluate(mem, x)
    minus_f_dot_d = float(-np.vdot(f_m3, d))
    g_dot_d = float(np.vdot(g_ddg, d))

    row: dict[str, Any] = {
        "name": case.name, "shape": case.shape, "vertices": int(len(x)),
        "faces": int(len(cells)), "mean_edge": mem.mean_edge_length(),
        "area": mem.area(), "volume": mem.volume(), **case.info,
        "E_ref": case.reference,
        "E_mem3dg_native": e_m3_native, "E_mem3dg": e_m3, "E_ddg": e_ddg,
        "energy_rel_diff_ddg_vs_mem3dg": rel(e_ddg, e_m3),
        "rel_err_mem3dg": None if case.reference is None else rel(e_m3, case.reference),
        "rel_err_ddg": None if case.reference is None else rel(e_ddg, case.reference),
        "mean_curvature_max_abs_diff": float(np.abs(ht_m3 - ht_ddg).max()),
        "dual_area_max_rel_diff": float(np.abs(a_m3 / a_ddg - 1.0).max()),
        "force_norm_ddg": gnorm,
        "force_rel_l2_diff": float(np.linalg.norm(diff)) / gnorm,
        "force_max_vertex_diff_over_max_force": float(
            np.linalg.norm(diff, axis=1).max() / np.linalg.norm(g_ddg, axis=1).max()),
        "force_cosine_mem3dg_vs_minus_grad": cosine,
        "fd_check": {
            "h": h,
            "mem3dg_slope_fd": slope_m3, "mem3dg_minus_force_dot_d": minus_f_dot_d,
            "mem3dg_rel_err": rel(minus_f_dot_d, slope_m3),
            "ddg_slope_fd": slope_ddg, "ddg_grad_dot_d": g_dot_d,
            "ddg_rel_err": rel(g_dot_d, slope_ddg),
        },
        "wall_s": {"mem3dg": t_m3, "ddg": t_ddg},
    }
    if fem and case.fem_mesh is not None:
        row["fem"] = fem_energies(case)
    return row


def fem_energies(case: Case) -> dict[str, Any]:
    """The FEM's E_b on the case's P2 mesh, curvature degrees 1 and 2."""
    x2, c2 = case.fem_mesh
    out = {}
    for deg in (1, 2):
        e_fem, t_fem = spheroid.fem_energy(x2, c2, deg)
        out[f"p2geom_k{deg}"] = {
            "E_b": float(e_fem), "wall_s": float(t_fem),
            "vertices": int(len(np.unique(c2[:, :3]))),
            "rel_err": None if case.reference is None else rel(float(e_fem), case.reference)}
    return out


# ---------------------------------------------------------------------- report
def versions(fem: bool) -> dict[str, Any]:
    """Package versions and the conditions of the run."""
    import pymem3dg
    import scipy

    out: dict[str, Any] = {"pymem3dg": pymem3dg.__version__, "numpy": np.__version__,
                           "scipy": scipy.__version__, "python": platform.python_version()}
    for dist in ("pymem3dg", "membrane-fem", "fenics-dolfinx"):
        try:
            out[f"dist:{dist}"] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            pass
    if fem:
        import dolfinx

        out["dolfinx"] = dolfinx.__version__
    return out


def fmt(v: float | None, spec: str) -> str:
    """``format(v, spec)``, or a dash of the same width for None."""
    width = int(re.match(r"\d*", spec).group() or 0)
    return f"{'-':>{width}}" if v is None else format(v, spec)


def print_table(rows: list[dict[str, Any]]) -> None:
    head = (f"{'mesh':<16}{'nv':>6}{'E_ref':>10}{'E_mem3dg':>12}{'E_ddg':>12}{'dE rel':>10}"
            f"{'err ref':>10}{'F rel L2':>10}{'ms m3dg':>9}{'ms ddg':>8}{'E fem k2':>11}")
    print(head)
    print("-" * len(head))
    for r in rows:
        fem = r.get("fem", {}).get("p2geom_k2", {}).get("E_b")
        print(f"{r['name']:<16}{r['vertices']:>6}{fmt(r['E_ref'], '10.5f')}"
              f"{r['E_mem3dg']:12.6f}{r['E_ddg']:12.6f}"
              f"{r['energy_rel_diff_ddg_vs_mem3dg']:10.1e}{fmt(r['rel_err_ddg'], '10.2e')}"
              f"{r['force_rel_l2_diff']:10.1e}{1e3 * r['wall_s']['mem3dg']:9.2f}"
              f"{1e3 * r['wall_s']['ddg']:8.2f}{fmt(fem, '11.6f')}")




def main(quick: bool, no_fem: bool, frame: Path | None, out: Path | None) -> None:
    """``scripts/bench_mem3dg.py``: every case compared, the table printed and, unless ``out``
    is None, written as JSON."""
    fem = not no_fem
    sizes = MESHES[:2] if quick else MESHES
    frame = frame.resolve() if frame is not None else latest_frame()
    rows = []
    for case in build_cases(sizes, frame, fem):
        row = compare(case, fem)
        rows.append(row)
        print(json.dumps({k: row[k] for k in ("name", "vertices", "E_mem3dg", "E_ddg",
                                              "force_rel_l2_diff")}), flush=True)
    print()
    print_table(rows)
    if out is None:
        return
    result = {
        "conventions": {
            "E_b": "kappa_b int H^2 dA, H = (k1 + k2)/2 (sphere 4 pi)",
            "mem3dg_factor": MEM3DG_FACTOR, "kappa_b": KAPPA_B,
            "E_mem3dg": "E_mem3dg_native / mem3dg_factor",
            "force": "Mem3DG force / mem3dg_factor vs -dE_b/dX of membrane_fem.ddg",
            "force_rel_l2_diff": "||F_mem3dg / 2 + grad E_ddg|| / ||grad E_ddg||",
            "wall_s": "best of 3, one energy + force evaluation",
        },
        "versions": versions(fem),
        "environment": {"omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
                        "cpus": os.cpu_count(), "loadavg": list(os.getloadavg()),
                        "date": time.strftime("%Y-%m-%dT%H:%M:%S")},
        "runs": rows,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {out}")
