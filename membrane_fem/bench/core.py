"""Core-solver benchmark (not a test).

1. Per-step wall time split into curvature (mass solve), assembly, LU factorisation, triangular
   solve and the rest (observables, mesh update, checks), on the paper's meshes
   (:func:`step_split`).
2. Error against run time of the Gamma = 0, l = 2 decay rate (theory -4.5) across meshes, time
   steps and curvature degrees (:func:`decay_case`).
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

from membrane_fem import _backend  # noqa: F401

# isort: split

from membrane_fem import scene as sc
from membrane_fem.linear import mode_rate
from membrane_fem.simulation import Simulation
from membrane_fem.spectral import growth_rate_theory


def step_split(vertices: int, steps: int) -> dict:
    """Set-up time and the per-step time by phase of a Gamma = 1 noise run."""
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
    """The l = 2 decay rate at Gamma = 0 (:func:`membrane_fem.linear.mode_rate`), its error
    and wall time."""
    t0 = time.perf_counter()
    rate, _ = mode_rate(2, 0.0, dt, vertices, nsteps, skip, 1e-4,
                        bending={"curvature_degree": degree})
    wall = time.perf_counter() - t0
    theory = float(growth_rate_theory(2, 0.0))
    return {"vertices": vertices, "dt": dt, "curvature_degree": degree, "steps": nsteps,
            "rate": rate, "theory": theory, "rel_error": rate / theory - 1, "wall_s": wall}


def main(quick: bool, out: Path, only: str | None) -> None:
    """``scripts/bench_core.py``: both parts (``only``: one, merged into an existing ``out``)."""
    split_meshes = [800] if quick else [3230, 12208]
    meshes = [412, 800] if quick else [412, 800, 1578, 3230]
    result = {"machine": {"host": platform.node(), "python": platform.python_version()},
              "step_split": [], "decay_l2": []}
    if only and out.exists():
        result = json.loads(out.read_text())
        result["step_split" if only == "split" else "decay_l2"] = []
    for nv in split_meshes if only != "decay" else []:
        r = step_split(nv, 3 if nv > 5000 else 5)
        print(json.dumps(r), flush=True)
        result["step_split"].append(r)
    cases = [(nv, dt, 2) for nv in meshes for dt in (1e-3, 5e-4)] + [(nv, 1e-3, 1)
                                                                     for nv in meshes[:2]]
    for nv, dt, degree in cases if only != "split" else []:
        r = decay_case(nv, dt, degree)
        print(json.dumps(r), flush=True)
        result["decay_l2"].append(r)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
