"""Lagged factorisation against fresh LU every step: amortised cost and trajectory difference.

For each case the same scene runs twice in this process, with ``solver.lagged_lu`` false
(MUMPS LU every solve) and true (GMRES preconditioned by an earlier LU, refactorised when a
solve needs more than ``solver.refactor_iterations`` iterations). Reported per case: wall time
per step, the linear-solver time per step (numeric factorisation + Krylov/triangular solves),
factorisations, GMRES iterations, and the largest difference between the two time series
(relative to each column's largest magnitude).

Writes ``--json`` (default results/benchmarks/bench_lagged.json; the tracked table: ``--json
docs/benchmarks/bench_lagged.json``; nothing with --quick).
Usage: ./mf python scripts/bench_lagged.py [--quick] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "benchmarks" / "bench_lagged.json"  # default --json

CASES = {
    # linear regime: Gamma = 1, l = 4 mode growth (the geometry changes slowly)
    "growth_l4_3230": {"gamma": 1.0, "mesh": {"vertices": 3230},
                       "initial": {"kind": "mode", "l": 4, "amplitude": 1e-3},
                       "time": {"dt": 4e-4, "t_end": 0.012}},
    # the collapse scene's buckling phase: noise relaxation, then nonlinear growth with the
    # step limiter active (the geometry and dt change every step)
    "collapse_to_0.03_3230": {"gamma": 1.0, "mesh": {"vertices": 3230},
                              "initial": {"kind": "noise", "amplitude": 1e-3, "seed": 1},
                              "time": {"dt": 1.2e-3, "t_end": 0.03},
                              "contact": {"enabled": True, "cutoff": 0.15}},
}
QUICK = {"growth_l4_800": dict(CASES["growth_l4_3230"], mesh={"vertices": 800})}


def run(raw: dict, lagged: bool) -> tuple[list[dict], dict]:
    from membrane_fem import scene as sc
    from membrane_fem.run import Simulation

    scene = sc.load(dict(raw, output={"shapes": False},
                         solver={"lagged_lu": lagged}))
    sim = Simulation(scene)
    tick = time.perf_counter()
    rows = sim.run(None, progress=False)
    wall = time.perf_counter() - tick
    t = sim.solver.timings
    n = len(rows)
    return rows, {"steps": n, "solves": sim.solves, "wall_per_step_s": wall / n,
                  "linear_solver_per_step_s": (t["factor"] + t["solve"]) / n,
                  "assemble_per_step_s": t["assemble"] / n, **dict(sim.solver.stats)}


def difference(a: list[dict], b: list[dict]) -> dict[str, float]:
    if [r["step"] for r in a] != [r["step"] for r in b]:
        return {"steps_differ": 1.0}
    out = {}
    for key in ("E_b", "E_p", "area", "volume", "D", "max_speed", "min_quality"):
        x = np.array([r[key] for r in a])
        y = np.array([r[key] for r in b])
        out[key] = float(np.abs(x - y).max() / max(np.abs(x).max(), 1e-300))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one 800-vertex case")
    ap.add_argument("--json", type=Path, default=OUT, help=f"output (default {OUT})")
    args = ap.parse_args()
    results = {}
    for name, raw in (QUICK if args.quick else CASES).items():
        ref, st_ref = run(raw, False)
        lag, st_lag = run(raw, True)
        diff = difference(ref, lag)
        results[name] = {"fresh_lu": st_ref, "lagged": st_lag,
                         "linear_solver_speedup": st_ref["linear_solver_per_step_s"]
                         / st_lag["linear_solver_per_step_s"],
                         "wall_speedup": st_ref["wall_per_step_s"] / st_lag["wall_per_step_s"],
                         "max_rel_difference": diff}
        print(name, json.dumps(results[name], indent=1), flush=True)
    if not args.quick:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        import os

        results["load_average_1_5_15min"] = list(os.getloadavg())  # other jobs on the machine
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
