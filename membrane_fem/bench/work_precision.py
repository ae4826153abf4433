"""Work-precision: error against wall time for FEM and the DDG baseline, in one run.

Panels:
  (i)  Gamma = 0 decay rates of l = 2 and l = 4 (theory -4.5, -50): FEM with curvature degree 1
       and 2 on 200, 412, 800, 1600 vertices in its fast configuration (the second-order
       extrapolated scheme with lagged LU, 10 steps of dt = 3e-3 for l = 2 and 3e-4 for l = 4,
       the rate fitted from step 2: the time error is below the spatial one, checked against
       dt / 3 in docs/performance.md); the DDG baseline (face and vertex tension) at its stable
       explicit steps, a +/- amplitude pair per rate (docs/ddg.md);
  (ii) the Gamma = 1 dominant growth rate (l = 4, theory 75.66) with the paper's dt = 0.0012:
       FEM Euler and extrapolated (lagged LU) on 412, 800, 1600 vertices;
  (iii) E_b of an oblate (1, 1, 0.5) and a prolate (1, 1, 2) spheroid against 1-D quadrature
       (:mod:`membrane_fem.bench.spheroid`): FEM k = 1, 2, DDG and, if pymem3dg is installed,
       Mem3DG (its energy is the DDG baseline's to round-off: docs/ddg.md).
Wall times include mesh generation and set-up (what a user waits for one number).
Ratios at each DDG l = 2 point: the DDG's wall time over that of the fastest FEM run with an
error at most the DDG's ("pareto"), and over the FEM wall time interpolated (log-log) on its
curve at the DDG's error where that lies within the curve's range.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from membrane_fem import ddg
from membrane_fem.bench import spheroid as bs
from membrane_fem.linear import mode_rate
from membrane_fem.spectral import growth_rate_theory
from meshes.sphere import sphere_arrays

ROOT = Path(__file__).resolve().parents[2]
TRACKED_JSON = ROOT / "docs" / "benchmarks" / "work_precision.json"  # read (--keep) only
PANELS = ("decay", "growth", "spheroid")
#: The DDG baseline's decay runs: (vertices, tension, l, dt), at its stable explicit steps.
DDG_DECAY = [(412, "face", 2, 1e-4), (800, "face", 2, 2.5e-5), (412, "vertex", 2, 5e-5),
             (800, "vertex", 2, 1.25e-5), (412, "face", 4, 1e-4), (800, "face", 4, 2.5e-5),
             (412, "vertex", 4, 5e-5), (800, "vertex", 4, 1.25e-5)]
STYLE = {"fem_k1": ("C0", "s"), "fem_k2": ("C1", "o"), "ddg_face": ("C2", "^"),
         "ddg_vertex": ("C3", "v"), "ddg": ("C2", "^"), "fem_k2_extrapolated": ("C4", "D"),
         "mem3dg": ("C5", "x")}


def fem_rate(l: int, gamma: float, vertices: int, dt: float, nsteps: int, skip: int,
             amplitude: float, degree: int = 2, scheme: str = "euler",
             lagged: bool = True) -> dict:
    """One FEM mode run (:func:`membrane_fem.linear.mode_rate`): its rate, error and wall
    time (scene, set-up and run)."""
    tick = time.perf_counter()
    rate, _ = mode_rate(l, gamma, dt, vertices, nsteps, skip, amplitude, scheme=scheme,
                        bending={"curvature_degree": degree},
                        solver={"linear": "lagged" if lagged else "lu"})
    wall = time.perf_counter() - tick
    theory = float(growth_rate_theory(l, gamma))
    return {"method": f"fem_k{degree}" + ("" if scheme == "euler" else "_extrapolated"),
            "l": l, "gamma": gamma, "vertices": vertices, "dt": dt, "steps": nsteps,
            "scheme": scheme, "lagged_lu": lagged, "rate": rate,
            "theory": theory, "rel_error": abs(rate / theory - 1.0), "wall_s": wall}


def ddg_rate(l: int, vertices: int, tension: str, dt: float) -> dict:
    """One DDG decay rate (a +/- amplitude pair, ``ddg.linear_mode_rate``) and its wall time."""
    skip, t_end = {2: (0.001, 0.004), 4: (0.0003, 0.0015)}[l]
    tick = time.perf_counter()
    rate, _ = ddg.linear_mode_rate(l, vertices, dt, t_end, skip=skip, tension=tension,
                                   row_every=max(1, int(round(1e-4 / dt))))
    wall = time.perf_counter() - tick
    theory = float(growth_rate_theory(l, 0.0))
    return {"method": f"ddg_{tension}", "l": l, "gamma": 0.0, "vertices": vertices, "dt": dt,
            "rate": rate, "theory": theory, "rel_error": abs(rate / theory - 1.0),
            "wall_s": wall}


def interpolate_wall(points: list[dict], error: float) -> float | None:
    """Wall time of a method's (error, wall) curve at ``error`` (log-log, within its range)."""
    pts = sorted((p["rel_error"], p["wall_s"]) for p in points)
    e = np.log([p[0] for p in pts])
    w = np.log([p[1] for p in pts])
    if len(pts) < 2 or not e.min() <= np.log(error) <= e.max():
        return None
    order = np.argsort(e)
    return float(np.exp(np.interp(np.log(error), e[order], w[order])))


def decay_panel(meshes: list[int], quick: bool) -> list[dict]:
    """Panel (i): the FEM's and the DDG's decay rates."""
    rows = []
    for l, dt in ((2, 3e-3), (4, 3e-4)):
        for nv in ([200] if not quick else []) + meshes:
            for k in (1, 2):
                r = fem_rate(l, 0.0, nv, dt, 10, 2, 1e-4, degree=k, scheme="extrapolated")
                rows.append({**r, "method": f"fem_k{k}"})  # the scheme is a field
                print(json.dumps(rows[-1]), flush=True)
    for nv, tension, l, dt in DDG_DECAY:
        rows.append(ddg_rate(l, nv, tension, dt))
        print(json.dumps(rows[-1]), flush=True)
    return rows


def growth_panel(meshes: list[int]) -> list[dict]:
    """Panel (ii): the Gamma = 1, l = 4 growth rate, Euler and extrapolated."""
    rows = []
    for nv in meshes:
        for scheme in ("euler", "extrapolated"):
            rows.append(fem_rate(4, 1.0, nv, 1.2e-3, 12, 3, 1e-4, scheme=scheme))
            print(json.dumps(rows[-1]), flush=True)
    return rows


def spheroid_panel(meshes: list[int]) -> list[dict]:
    """Panel (iii): every method's spheroid E_b error and wall time."""
    rows = []
    for nv in meshes:
        x2, c2 = sphere_arrays(nv, 2)
        x1, c1 = sphere_arrays(nv, 1)
        for name, (a, c) in bs.SHAPES.items():
            ref = bs.reference(a, c)
            s = np.array([a, a, c])
            for k in (1, 2):
                e, w = bs.fem_energy(x2 * s, c2, k)
                rows.append({"method": f"fem_k{k}", "shape": name, "vertices": nv,
                             "rel_error": abs(e / ref - 1), "wall_s": w})
            d = bs.ddg_energy(x1 * s, c1)
            rows.append({"method": "ddg", "shape": name, "vertices": nv,
                         "rel_error": abs(d[0] / ref - 1), "wall_s": d[1]})
            m = bs.mem3dg_energy(x1 * s, c1)
            if m is not None:
                rows.append({"method": "mem3dg", "shape": name, "vertices": nv,
                             "rel_error": abs(m[0] / ref - 1), "wall_s": m[1]})
    return rows


def l2_ratios(decay: list[dict]) -> list[dict]:
    """The wall-time ratios at the DDG's l = 2 errors (the module docstring)."""
    ratios = []
    for p in decay:
        if not (p["method"].startswith("ddg") and p["l"] == 2):
            continue
        for k in (1, 2):
            fem = [q for q in decay if q["method"] == f"fem_k{k}" and q["l"] == 2]
            w = interpolate_wall(fem, p["rel_error"])
            better = [q for q in fem if q["rel_error"] <= p["rel_error"]]
            best = min(better, key=lambda q: q["wall_s"]) if better else None
            ratios.append({"ddg": p["method"], "vertices": p["vertices"],
                           "error": p["rel_error"], "ddg_wall_s": p["wall_s"],
                           "fem": f"fem_k{k}", "fem_interpolated_wall_s": w,
                           "speedup_interpolated": None if w is None else p["wall_s"] / w,
                           "fem_pareto": None if best is None else
                           {key: best[key] for key in ("vertices", "rel_error", "wall_s")},
                           "speedup_pareto": None if best is None
                           else p["wall_s"] / best["wall_s"]})
    return ratios


def figure(out: dict, path: Path) -> None:
    """The three panels, error against wall time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.9))
    for l, fill in ((2, True), (4, False)):
        for m in ("fem_k1", "fem_k2", "ddg_face", "ddg_vertex"):
            pts = sorted((p["wall_s"], p["rel_error"]) for p in out["decay"]
                         if p["method"] == m and p["l"] == l)
            if pts:
                c, mk = STYLE[m]
                axes[0].loglog(*zip(*pts, strict=True), marker=mk, color=c,
                               ls="-" if fill else ":", mfc=c if fill else "none",
                               label=f"{m}, l={l}")
    axes[0].set_title(r"$\Gamma=0$ decay rates")
    for m in ("fem_k2", "fem_k2_extrapolated"):
        pts = sorted((p["wall_s"], p["rel_error"]) for p in out["growth"] if p["method"] == m)
        c, mk = STYLE[m]
        axes[1].loglog(*zip(*pts, strict=True), marker=mk, color=c, label=m)
    axes[1].set_title(r"$\Gamma=1$, $\ell=4$ growth, $\Delta t=0.0012$")
    for m in ("fem_k1", "fem_k2", "ddg", "mem3dg"):
        for shape, ls in (("oblate", "-"), ("prolate", "--")):
            pts = sorted((p["wall_s"], p["rel_error"]) for p in out["spheroid"]
                         if p["method"] == m and p["shape"] == shape)
            if not pts:
                continue
            c, mk = STYLE[m]
            axes[2].loglog(*zip(*pts, strict=True), marker=mk, color=c, ls=ls,
                           label=f"{m} {shape}")
    axes[2].set_title(r"spheroid $E_b$")
    for ax in axes:
        ax.set_xlabel("wall time / s")
        ax.legend(fontsize=6)
    axes[0].set_ylabel("relative error")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)


def main(quick: bool, panels: set[str], json_path: Path, figure_path: Path,
         keep: Path | None) -> None:
    """``scripts/work_precision.py``: runs ``panels`` (412 and 800 vertices with ``quick``),
    keeps the others from ``keep`` (default: ``json_path`` if it exists, else the tracked
    table), writes the JSON and the figure."""
    keep = keep or (json_path if json_path.exists() else TRACKED_JSON)
    meshes = [412, 800] if quick else [412, 800, 1600]
    out: dict = {"decay": [], "growth": [], "spheroid": []}
    if keep.exists():
        old = json.loads(keep.read_text())
        for k in PANELS:
            if k not in panels:
                out[k] = old.get(k, [])
                out[f"{k}_load_average_start"] = old.get(f"{k}_load_average_start",
                                                         old.get("load_average_start"))
    for k in panels:
        out[f"{k}_load_average_start"] = list(os.getloadavg())
    if "decay" in panels:
        out["decay"] = decay_panel(meshes, quick)
    if "growth" in panels:
        out["growth"] = growth_panel(meshes)
    if "spheroid" in panels:
        out["spheroid"] = spheroid_panel(meshes + ([3230] if not quick else []))
    out["l2_ratios"] = l2_ratios(out["decay"])
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(out, indent=2) + "\n")
    figure(out, figure_path)
    print(json.dumps(out["l2_ratios"], indent=1))
