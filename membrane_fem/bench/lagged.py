"""Lagged factorisation against fresh LU every step: amortised cost and trajectory difference.

For each case the same scene runs twice in this process, with ``solver.linear`` = lu
(MUMPS LU every solve) and true (GMRES preconditioned by an earlier LU, refactorised when a
solve needs more than ``solver.refactor_iterations`` iterations). Reported per case: wall time
per step, the linear-solver time per step (numeric factorisation + Krylov/triangular solves),
factorisations, GMRES iterations, and the largest difference between the two time series
(relative to each column's largest magnitude).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from membrane_fem import _backend  # noqa: F401

# isort: split

from membrane_fem import scene as sc
from membrane_fem.simulation import Simulation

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
    """One case with or without lagged LU: its rows and its cost."""
    scene = sc.load(dict(raw, output={"shapes": False},
                         solver={"linear": "lagged" if lagged else "lu"}))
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
    """The largest difference of each column between two runs, relative to its magnitude."""
    if [r["step"] for r in a] != [r["step"] for r in b]:
        return {"steps_differ": 1.0}
    out = {}
    for key in ("E_b", "E_p", "area", "volume", "D", "max_speed", "min_quality"):
        x = np.array([r[key] for r in a])
        y = np.array([r[key] for r in b])
        out[key] = float(np.abs(x - y).max() / max(np.abs(x).max(), 1e-300))
    return out



def main(quick: bool, json_path: Path) -> None:
    """``scripts/bench_lagged.py``: every case both ways (one 800-vertex case with ``quick``,
    then nothing is written)."""
    results = {}
    for name, raw in (QUICK if quick else CASES).items():
        ref, st_ref = run(raw, False)
        lag, st_lag = run(raw, True)
        diff = difference(ref, lag)
        results[name] = {"fresh_lu": st_ref, "lagged": st_lag,
                         "linear_solver_speedup": st_ref["linear_solver_per_step_s"]
                         / st_lag["linear_solver_per_step_s"],
                         "wall_speedup": st_ref["wall_per_step_s"] / st_lag["wall_per_step_s"],
                         "max_rel_difference": diff}
        print(name, json.dumps(results[name], indent=1), flush=True)
    if not quick:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        results["load_average_1_5_15min"] = list(os.getloadavg())  # other jobs on the machine
        json_path.write_text(json.dumps(results, indent=2) + "\n")
