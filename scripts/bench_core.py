"""Core-solver benchmark (writes JSON; not a test).

1. Per-step wall time split into curvature (mass solve), assembly, LU factorisation, triangular
   solve and the rest (observables, mesh update, checks), on the paper's meshes.
2. Error against run time of the Gamma = 0, l = 2 decay rate (theory -4.5) across meshes, time
   steps and curvature degrees.

Usage: ./mf python scripts/bench_core.py [--quick] [--out results/benchmarks/bench_core.json]
(the tracked table: ``--out docs/benchmarks/bench_core.json``)
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from membrane_fem import _backend  # noqa: F401
from membrane_fem import scene as sc
from membrane_fem.run import Simulation
from membrane_fem.spectral import fit_rate, growth_rate_theory


def step_split(vertices: int, steps: int) -> dict:
    s = sc.load({"gamma": 1.0, "mesh": {"vertices": vertices},
                 "initial": {"kind": "noise", "amplitude": 1e-3, "seed": 1},
                 "time": {"dt": 1.2e-3, "t_end": 1.2e-3 * steps}, "output": {"shapes": False}})
    t0 = time.perf_counter()
    sim = Simulation(s)
    setup = time.perf_counter() - t0
    sim.solver.solve()  # warm-up: first factorisation includes the symbolic analysis
    sim.solver.timings.clear()
    t0 = time.perf_counter()
    sim.run(None, progress=False)
    total = (time.perf_counter() - t0) / (steps + 1)
    split = {k: v / (steps + 1) for k, v in sim.solver.timings.items()}
    split["rest"] = total - sum(split.values())
    return {"vertices": sim.mesh.topology.index_map(0).size_global,
            "dofs": int(sim.solver.N + 6), "setup_s": setup, "per_step_s": total,
            "split_s": split}


def decay_case(vertices: int, dt: float, degree: int, nsteps: int = 30, skip: int = 5) -> dict:
    s = sc.load({"gamma": 0.0, "mesh": {"vertices": vertices},
                 "initial": {"kind": "mode", "l": 2, "amplitude": 1e-4},
                 "bending": {"curvature_degree": degree},
                 "time": {"dt": dt, "t_end": dt * nsteps}, "output": {"shapes": False}})
    t0 = time.perf_counter()
    rows = Simulation(s).run(None, progress=False)
    wall = time.perf_counter() - t0
    t = np.array([r["t"] for r in rows])[skip:]
    a = np.array([r["mode_amplitude"] for r in rows])[skip:]
    rate = fit_rate(t, a)
    theory = float(growth_rate_theory(2, 0.0))
    return {"vertices": vertices, "dt": dt, "curvature_degree": degree, "steps": nsteps,
            "rate": rate, "theory": theory, "rel_error": rate / theory - 1, "wall_s": wall}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="small meshes only")
    ap.add_argument("--out", type=Path, default=Path("results/benchmarks/bench_core.json"))
    ap.add_argument("--only", choices=("split", "decay"), default=None,
                    help="run one part and merge it into an existing --out")
    args = ap.parse_args()
    split_meshes = [800] if args.quick else [3230, 12208]
    meshes = [412, 800] if args.quick else [412, 800, 1578, 3230]
    result = {"machine": {"host": platform.node(), "python": platform.python_version()},
              "step_split": [], "decay_l2": []}
    if args.only and args.out.exists():
        result = json.loads(args.out.read_text())
        result["step_split" if args.only == "split" else "decay_l2"] = []
    for nv in split_meshes if args.only != "decay" else []:
        r = step_split(nv, 3 if nv > 5000 else 5)
        print(json.dumps(r), flush=True)
        result["step_split"].append(r)
    for nv in meshes if args.only != "split" else []:
        for dt in (1e-3, 5e-4):
            r = decay_case(nv, dt, 2)
            print(json.dumps(r), flush=True)
            result["decay_l2"].append(r)
    for nv in meshes[:2] if args.only != "split" else []:
        r = decay_case(nv, 1e-3, 1)
        print(json.dumps(r), flush=True)
        result["decay_l2"].append(r)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
