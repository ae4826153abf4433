"""DDG Stokes baseline (membrane_fem/ddg/): Gamma = 0 decay rates of l = 2 and l = 4 against the
linear theory on the gmsh P1 spheres, the sphere bending-energy convergence and the explicit
stability limit (scripts/ddg_rates.py; tables in docs/ddg.md).

Rates: a +-1e-3 pair of mode runs (ddg.linear_mode_rate: the odd part cancels the discrete
sphere's own relaxation and the O(eps) fitting bias), forward Euler at a fixed dt below the
measured stability limit, rate fitted (spectral.fit_rate) over the same time window on every mesh:
l = 2 on t in [0.001, 0.004], l = 4 on t in [0.0003, 0.0015]. 3230 vertices is not run
dynamically (dt ~ 0.08 h^4 = 1.6e-6 would need ~5000 steps per pair); its cost per step is
measured and the projected wall time reported instead.
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from membrane_fem import ddg
from membrane_fem.spectral import growth_rate_theory
from meshes.sphere import sphere_arrays

WINDOWS = {2: (0.001, 0.004), 4: (0.0003, 0.0015)}


def energy_convergence(meshes: list[int]) -> dict:
    """The sphere's E_b against 4 pi on every mesh, and the slopes of its error in h."""
    rows = []
    for n in meshes:
        x, cells = sphere_arrays(n, 1)
        mem = ddg.DDGMembrane(x, cells)
        e = mem.bending_energy()
        rows.append({"vertices": len(x), "target": n, "h": mem.mean_edge_length(), "E_b": e,
                     "rel_error": e / (4 * math.pi) - 1})
        r = rows[-1]
        print(f"energy  n={len(x):6d}  h={r['h']:.4f}  E_b/4pi-1={r['rel_error']:.3e}", flush=True)
    h = np.array([r["h"] for r in rows])
    err = np.array([r["rel_error"] for r in rows])
    slope_all = float(np.polyfit(np.log(h), np.log(err), 1)[0])
    slope_fine = float(np.polyfit(np.log(h[-3:]), np.log(err[-3:]), 1)[0])
    return {"rows": rows, "slope_h_all": slope_all, "slope_h_finest3": slope_fine}


def stability(meshes: list[int]) -> list[dict]:
    """The measured explicit stability limit of both tensions on every mesh."""
    rows = []
    for n in meshes:
        x, cells = sphere_arrays(n, 1)
        for tension in ("face", "vertex"):
            mem = ddg.DDGMembrane(x, cells, tension=tension)
            tick = time.perf_counter()
            dt_max, rho = ddg.stability_limit(mem)
            h = mem.mean_edge_length()
            rows.append({"vertices": len(x), "tension": tension, "h": h, "dt_max": dt_max,
                         "C_dt_over_h4": dt_max / h**4, "seconds": time.perf_counter() - tick})
            print(f"stab    n={len(x):6d}  {tension:6s}  dt_max={dt_max:.3e}  "
                  f"dt/h^4={dt_max / h**4:.3f}", flush=True)
    return rows


def rate_case(n: int, tension: str, l: int, dt: float) -> dict:
    """One decay rate from a +-1e-3 pair of mode runs, with its local rates and cost."""
    skip, t_end = WINDOWS[l]
    theory = float(growth_rate_theory(l, 0.0))
    every = max(1, int(round(1e-4 / dt)))  # sample amplitude every ~1e-4 t_c
    rate, info = ddg.linear_mode_rate(l, n, dt, t_end, skip=skip, tension=tension,
                                      row_every=every)
    t = info["t"]
    odd = 0.5 * (info["plus"] - info["minus"])
    sel = t >= skip - 1e-12
    local = np.diff(np.log(np.abs(odd[sel]))) / np.diff(t[sel])
    row = {"vertices": n, "tension": tension, "l": l, "dt": dt, "window": [skip, t_end],
           "rate": rate, "theory": theory, "rel_error": rate / theory - 1,
           "local_rate_first": float(local[0]), "local_rate_last": float(local[-1]),
           "steps_per_run": info["steps"], "wall_seconds_pair": info["seconds"],
           "seconds_per_step": info["seconds"] / (2 * info["steps"]),
           "max_residual_over_D": info["max_residual_over_D"],
           "final_area_drift": info["final_area_drift"]}
    print(f"rate    n={n:5d} {tension:6s} l={l} dt={dt:.2e}  sigma={rate:8.3f}  "
          f"theory={theory:6.1f}  err={row['rel_error']:+.4f}  "
          f"local {local[0]:.2f}..{local[-1]:.2f}  {info['seconds']:.0f}s", flush=True)
    return row


def step_cost(n: int, nsteps: int = 4) -> dict:
    """The cost per step on a mesh not run dynamically, and the projected time of a pair."""
    x, cells = sphere_arrays(n, 1)
    mem = ddg.DDGMembrane(x, cells)
    h = mem.mean_edge_length()
    dt = 0.5 * ddg.STABILITY_C * h**4
    mem.step(dt)  # first factorisation
    tick = time.perf_counter()
    for _ in range(nsteps):
        mem.step(dt)
    per = (time.perf_counter() - tick) / nsteps
    steps_l2 = int(round(WINDOWS[2][1] / dt))
    return {"vertices": len(x), "h": h, "dt_default": dt, "seconds_per_step": per,
            "steps_for_l2_window": steps_l2, "projected_seconds_l2_pair": 2 * steps_l2 * per,
            "note": "skipped: too slow for the explicit scheme within the time budget"}


#: (vertices, tension, l, dt): dt ~ half the measured limit (face), a quarter (vertex: its
#: limit falls ~2.5x as the mesh relaxes); 412 also at dt/2 to show the time error.
CASES = [(412, "face", 2, 1e-4), (412, "face", 2, 5e-5), (412, "face", 4, 1e-4),
         (412, "face", 4, 5e-5), (412, "vertex", 2, 5e-5), (412, "vertex", 4, 5e-5),
         (800, "face", 2, 2.5e-5), (800, "face", 4, 2.5e-5),
         (800, "vertex", 2, 1.25e-5), (800, "vertex", 4, 1.25e-5)]
FULL_CASES = [(1600, "face", 2, 1e-5), (1600, "face", 4, 1e-5), (1600, "vertex", 4, 4e-6)]


def main(quick: bool, out: Path) -> None:
    """``scripts/ddg_rates.py``: energy convergence, stability limits and rates (412 and 800
    vertices with ``quick``) to ``out``."""
    t0 = time.perf_counter()
    result: dict = {"script": "scripts/ddg_rates.py", "quick": quick,
                    "host": platform.node(), "loadavg_start": list(os.getloadavg())}
    result["energy"] = energy_convergence([412, 800, 1600] if quick
                                          else [412, 800, 1600, 3230, 6400, 12208])
    result["stability"] = stability([412, 800] if quick else [412, 800, 1600])
    result["rates"] = [rate_case(*c) for c in CASES + ([] if quick else FULL_CASES)]
    if not quick:
        result["skipped_3230"] = step_cost(3230)
        print("3230:", result["skipped_3230"], flush=True)
    result["total_seconds"] = time.perf_counter() - t0
    result["loadavg_end"] = list(os.getloadavg())
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out} ({result['total_seconds']:.0f} s)")
