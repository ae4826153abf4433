"""Explicit against linearly implicit contact (``contact.implicit``): steps, cost and chatter.

Each case runs twice in this process, with the contact load taken at X^n (explicit) and at
X^n + dt v through its stiffness (implicit). Reported per case: steps, wall time, wall time per
step and per unit simulated time, where the time goes (contact, assembly, factorisation, solve),
a chatter index (median |ln(v_max^{n+1} / v_max^n)| over the steps in contact: 0 for a smooth
speed history, ~0.3-1 when the speed jumps from step to step), the median step in contact, the
power-budget residual relative to D in contact, and E_b, E_c at the end.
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

COLLAPSE = {"initial": {"kind": "noise", "amplitude": 1e-3, "seed": 1},
            "solver": {"linear": "lagged"}}
CASES = {
    # Gamma = 2 on 800 vertices: the explicit penalty chatters once the vesicle has collapsed
    "gamma2_800_to_0.04": dict(COLLAPSE, gamma=2.0, mesh={"vertices": 800},
                               time={"t_end": 0.04}, contact={"enabled": True}),
    # Gamma = 1 on 412 vertices through first contact (tests/test_contact_dynamics.py)
    "gamma1_412_to_0.07": dict(COLLAPSE, gamma=1.0, mesh={"vertices": 412},
                               time={"t_end": 0.07}, contact={"enabled": True}),
}
QUICK = {"gamma1_412_to_0.07": CASES["gamma1_412_to_0.07"]}


def run(raw: dict, implicit: bool) -> dict:
    """One case with explicit or implicit contact: its cost, chatter and end state."""
    contact = dict(raw["contact"], implicit=implicit)
    scene = sc.load(dict(raw, contact=contact, output={"shapes": False}))
    sim = Simulation(scene)
    tick = time.perf_counter()
    rows = sim.run(None, progress=False)
    wall = time.perf_counter() - tick
    touching = [r for r in rows if r["contact_flagged"] > 0]
    v = np.array([r["max_speed"] for r in touching])
    chatter = float(np.median(np.abs(np.diff(np.log(v))))) if len(v) > 2 else 0.0
    last = rows[-1]
    return {"steps": len(rows), "wall_s": wall, "wall_per_step_s": wall / len(rows),
            "wall_per_unit_time_s": wall / last["t"],
            "timings_s": {k: round(x, 2) for k, x in sim.solver.timings.items()},
            **dict(sim.solver.stats),
            "steps_in_contact": len(touching),
            "median_dt_in_contact": float(np.median([r["dt"] for r in touching]))
            if touching else None,
            "chatter_index": chatter,
            "median_abs_residual_over_D_in_contact": float(np.median(
                [abs(r["residual"]) / r["D"] for r in touching])) if touching else None,
            "max_abs_area_drift": max(abs(r["area_drift"]) for r in rows),
            "t_first_contact": touching[0]["t"] if touching else None,
            "E_b_end": last["E_b"], "E_c_end": last["E_c"], "t_end": last["t"]}



def main(cases: dict[str, dict], json_path: Path, quick: bool) -> None:
    """``scripts/bench_implicit_contact.py``: every case both ways; unless ``quick``, each
    result is added to the cases already in ``json_path`` as it is measured."""
    results = json.loads(json_path.read_text()) if json_path.exists() and not quick else {}
    for name, raw in cases.items():
        exp, imp = run(raw, False), run(raw, True)
        results[name] = {"explicit": exp, "implicit": imp,
                         "step_ratio": exp["steps"] / imp["steps"],
                         "wall_speedup": exp["wall_s"] / imp["wall_s"],
                         "E_b_end_rel_difference": imp["E_b_end"] / exp["E_b_end"] - 1.0}
        print(name, json.dumps(results[name], indent=1), flush=True)
        if not quick:
            results["load_average_1_5_15min"] = list(os.getloadavg())
            json_path.parent.mkdir(parents=True, exist_ok=True)
            json_path.write_text(json.dumps(results, indent=2) + "\n")
