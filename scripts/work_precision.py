"""Work-precision: error against wall time for FEM and the DDG baseline, in one run.

Panels (``--figure``, default results/figures/work_precision.png; numbers in ``--json``, default
results/benchmarks/work_precision.json; the tracked files need ``--figure
docs/figures/work_precision.png --json docs/benchmarks/work_precision.json``):
  (i)  Gamma = 0 decay rates of l = 2 and l = 4 (theory -4.5, -50): FEM with curvature degree 1
       and 2 on 200, 412, 800, 1600 vertices in its fast configuration (the second-order
       extrapolated scheme with lagged LU, 10 steps of dt = 3e-3 for l = 2 and 3e-4 for l = 4,
       the rate fitted from step 2: the time error is below the spatial one, checked against
       dt / 3 in docs/performance.md); the DDG baseline (face and vertex tension) at its stable
       explicit steps, a +/- amplitude pair per rate (docs/ddg.md);
  (ii) the Gamma = 1 dominant growth rate (l = 4, theory 75.66) with the paper's dt = 0.0012:
       FEM Euler and extrapolated (lagged LU) on 412, 800, 1600 vertices;
  (iii) E_b of an oblate (1, 1, 0.5) and a prolate (1, 1, 2) spheroid against 1-D quadrature
       (scripts/bench_spheroid.py): FEM k = 1, 2, DDG and, if pymem3dg is installed, Mem3DG
       (its energy is the DDG baseline's to round-off: docs/ddg.md). ``--spheroid-only`` redoes
       panel (iii) in one run and keeps (i) and (ii) from the ``--keep`` JSON.
Wall times include mesh generation and set-up (what a user waits for one number).
Ratios at each DDG l = 2 point: the DDG's wall time over that of the fastest FEM run with an
error at most the DDG's ("pareto"), and over the FEM wall time interpolated (log-log) on its
curve at the DDG's error where that lies within the curve's range.

Usage: ./mf python scripts/work_precision.py [--quick] [--panels decay,growth,spheroid]
        [--json FILE] [--figure FILE.png] [--keep FILE]
(panels not run are kept from ``--keep``: default the ``--json`` file if it exists, else the
tracked docs/benchmarks/work_precision.json, which is only read)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
OUT_JSON = ROOT / "results" / "benchmarks" / "work_precision.json"  # default --json
OUT_FIG = ROOT / "results" / "figures" / "work_precision.png"  # default --figure
TRACKED_JSON = ROOT / "docs" / "benchmarks" / "work_precision.json"  # read (--keep) only


def fem_rate(l: int, gamma: float, vertices: int, dt: float, nsteps: int, skip: int,
             amplitude: float, degree: int = 2, scheme: str = "euler",
             lagged: bool = True) -> dict:
    from membrane_fem import scene as sc
    from membrane_fem.run import Simulation
    from membrane_fem.spectral import fit_rate, growth_rate_theory

    tick = time.perf_counter()
    s = sc.load({"gamma": gamma, "mesh": {"vertices": vertices},
                 "initial": {"kind": "mode", "l": l, "amplitude": amplitude},
                 "bending": {"curvature_degree": degree},
                 "time": {"dt": dt, "t_end": dt * nsteps, "scheme": scheme},
                 "output": {"shapes": False}, "solver": {"lagged_lu": lagged}})
    rows = Simulation(s).run(None, progress=False)
    wall = time.perf_counter() - tick
    t = np.array([r["t"] for r in rows])[skip:]
    a = np.array([r["mode_amplitude"] for r in rows])[skip:]
    rate = fit_rate(t, a)
    theory = float(growth_rate_theory(l, gamma))
    return {"method": f"fem_k{degree}" + ("" if scheme == "euler" else "_extrapolated"),
            "l": l, "gamma": gamma, "vertices": vertices, "dt": dt, "steps": nsteps,
            "scheme": scheme, "lagged_lu": lagged, "rate": rate,
            "theory": theory, "rel_error": abs(rate / theory - 1.0), "wall_s": wall}


def ddg_rate(l: int, vertices: int, tension: str, dt: float) -> dict:
    from membrane_fem import ddg
    from membrane_fem.spectral import growth_rate_theory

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="412 and 800 vertices only")
    ap.add_argument("--panels", default="decay,growth,spheroid",
                    help="panels to run (the others are kept from the existing JSON; "
                         "'none': only the ratios and the figure)")
    ap.add_argument("--spheroid-only", action="store_true", help="the same as --panels spheroid")
    ap.add_argument("--json", type=Path, default=OUT_JSON, help=f"numbers (default {OUT_JSON})")
    ap.add_argument("--figure", type=Path, default=OUT_FIG, help=f"figure (default {OUT_FIG})")
    ap.add_argument("--keep", type=Path, default=None,
                    help="JSON the panels not run are taken from (default: --json if it exists, "
                         f"else {TRACKED_JSON})")
    args = ap.parse_args()
    keep = args.keep or (args.json if args.json.exists() else TRACKED_JSON)
    panels = {"spheroid"} if args.spheroid_only else set(args.panels.split(",")) - {"none"}
    if not panels <= {"decay", "growth", "spheroid"}:
        ap.error(f"unknown panel in {args.panels!r}")
    meshes = [412, 800] if args.quick else [412, 800, 1600]
    out: dict = {"decay": [], "growth": [], "spheroid": []}
    if keep.exists():
        old = json.loads(keep.read_text())
        for k in ("decay", "growth", "spheroid"):
            if k not in panels:
                out[k] = old.get(k, [])
                out[f"{k}_load_average_start"] = old.get(f"{k}_load_average_start",
                                                         old.get("load_average_start"))
    for k in panels:
        out[f"{k}_load_average_start"] = list(os.getloadavg())
    fem_meshes = ([200] if not args.quick else []) + meshes
    for l, dt in ((2, 3e-3), (4, 3e-4)) if "decay" in panels else ():
        for nv in fem_meshes:
            for k in (1, 2):
                r = fem_rate(l, 0.0, nv, dt, 10, 2, 1e-4, degree=k, scheme="extrapolated")
                out["decay"].append({**r, "method": f"fem_k{k}"})  # the scheme is a field
                print(json.dumps(out["decay"][-1]), flush=True)
    for nv, tension, l, dt in [(412, "face", 2, 1e-4), (800, "face", 2, 2.5e-5),
                               (412, "vertex", 2, 5e-5), (800, "vertex", 2, 1.25e-5),
                               (412, "face", 4, 1e-4), (800, "face", 4, 2.5e-5),
                               (412, "vertex", 4, 5e-5), (800, "vertex", 4, 1.25e-5)
                               ] if "decay" in panels else ():
        out["decay"].append(ddg_rate(l, nv, tension, dt))
        print(json.dumps(out["decay"][-1]), flush=True)
    for nv in meshes if "growth" in panels else ():
        for scheme in ("euler", "extrapolated"):
            out["growth"].append(fem_rate(4, 1.0, nv, 1.2e-3, 12, 3, 1e-4, scheme=scheme))
            print(json.dumps(out["growth"][-1]), flush=True)
    import bench_spheroid as bs

    from meshes.sphere import sphere_arrays

    for nv in (meshes + ([3230] if not args.quick else [])) if "spheroid" in panels else ():
        x2, c2 = sphere_arrays(nv, 2)
        x1, c1 = sphere_arrays(nv, 1)
        for name, (a, c) in bs.SHAPES.items():
            ref = bs.reference(a, c)
            s = np.array([a, a, c])
            for k in (1, 2):
                e, w = bs.fem_energy(x2 * s, c2, k)
                out["spheroid"].append({"method": f"fem_k{k}", "shape": name, "vertices": nv,
                                        "rel_error": abs(e / ref - 1), "wall_s": w})
            d = bs.ddg_energy(x1 * s, c1)
            out["spheroid"].append({"method": "ddg", "shape": name, "vertices": nv,
                                    "rel_error": abs(d[0] / ref - 1), "wall_s": d[1]})
            m = bs.mem3dg_energy(x1 * s, c1)
            if m is not None:
                out["spheroid"].append({"method": "mem3dg", "shape": name, "vertices": nv,
                                        "rel_error": abs(m[0] / ref - 1), "wall_s": m[1]})
    # ratios at the DDG's l = 2 errors
    ratios = []
    for p in out["decay"]:
        if p["method"].startswith("ddg") and p["l"] == 2:
            for k in (1, 2):
                fem = [q for q in out["decay"] if q["method"] == f"fem_k{k}" and q["l"] == 2]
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
    out["l2_ratios"] = ratios
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2) + "\n")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.9))
    style = {"fem_k1": ("C0", "s"), "fem_k2": ("C1", "o"), "ddg_face": ("C2", "^"),
             "ddg_vertex": ("C3", "v"), "ddg": ("C2", "^"), "fem_k2_extrapolated": ("C4", "D"),
             "mem3dg": ("C5", "x")}
    for l, fill in ((2, True), (4, False)):
        for m in ("fem_k1", "fem_k2", "ddg_face", "ddg_vertex"):
            pts = sorted((p["wall_s"], p["rel_error"]) for p in out["decay"]
                         if p["method"] == m and p["l"] == l)
            if pts:
                c, mk = style[m]
                axes[0].loglog(*zip(*pts, strict=True), marker=mk, color=c,
                               ls="-" if fill else ":", mfc=c if fill else "none",
                               label=f"{m}, l={l}")
    axes[0].set_title(r"$\Gamma=0$ decay rates")
    for m in ("fem_k2", "fem_k2_extrapolated"):
        pts = sorted((p["wall_s"], p["rel_error"]) for p in out["growth"] if p["method"] == m)
        c, mk = style[m]
        axes[1].loglog(*zip(*pts, strict=True), marker=mk, color=c, label=m)
    axes[1].set_title(r"$\Gamma=1$, $\ell=4$ growth, $\Delta t=0.0012$")
    for m in ("fem_k1", "fem_k2", "ddg", "mem3dg"):
        for shape, ls in (("oblate", "-"), ("prolate", "--")):
            pts = sorted((p["wall_s"], p["rel_error"]) for p in out["spheroid"]
                         if p["method"] == m and p["shape"] == shape)
            if not pts:
                continue
            c, mk = style[m]
            axes[2].loglog(*zip(*pts, strict=True), marker=mk, color=c, ls=ls,
                           label=f"{m} {shape}")
    axes[2].set_title(r"spheroid $E_b$")
    for ax in axes:
        ax.set_xlabel("wall time / s")
        ax.legend(fontsize=6)
    axes[0].set_ylabel("relative error")
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=130)
    print(json.dumps(out["l2_ratios"], indent=1))


if __name__ == "__main__":
    main()
