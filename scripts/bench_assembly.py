"""Where a step's time goes beside the linear solve: assembly by block, curvature, bordering.

On the growth scene's mesh (Gamma = 1, noise; default the paper's 3230 vertices) it times, each
as the mean of ``--repeat`` calls on the same geometry:

- ``MembraneSolver.solve()`` as a whole and by phase (curvature, assembly, factorisation, solve):
  the ratio solve() / (factorisation + solve) is the issue's "per-step time over the bare linear
  solve" for one linearly implicit Euler step with a fresh LU;
- the assembly of each block of the bilinear form into its own PETSc matrix, and of the square
  velocity block into dolfinx's native CSR matrix (the cost of PETSc insertion);
- the bordering with the six rigid modes (rigid columns, CSR extraction, COO values).

Writes docs/benchmarks/bench_assembly.json. Usage:
    ./mf python scripts/bench_assembly.py [--vertices 3230] [--repeat 3]
"""

from __future__ import annotations  # noqa: I001 (membrane_fem._backend first)

import argparse
import json
import os
import time
from pathlib import Path

from membrane_fem import _backend  # noqa: F401  (PETSc before dolfinx)

import dolfinx.fem.petsc as fpetsc  # noqa: E402
from dolfinx import fem  # noqa: E402

from membrane_fem import scene as msc  # noqa: E402
from membrane_fem.run import Simulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def mean_seconds(f, repeat: int) -> float:
    f()  # warm-up (first-call allocations)
    tick = time.perf_counter()
    for _ in range(repeat):
        f()
    return (time.perf_counter() - tick) / repeat


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=3230)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path,
                    default=ROOT / "docs" / "benchmarks" / "bench_assembly.json")
    args = ap.parse_args()
    scene = msc.load("growth", {"gamma": 1.0, "mesh.vertices": args.vertices,
                                "time.t_end": 0.001})
    s = Simulation(scene).solver
    out: dict = {"vertices": args.vertices, "cells": s.mesh.topology.index_map(2).size_global,
                 "unknowns": s.N + 6, "load_average_before": list(os.getloadavg())}

    n = args.repeat
    s.solve()  # warm-up: the first factorisation includes MUMPS' symbolic analysis
    for key in s.timings:
        s.timings[key] = 0.0
    tick = time.perf_counter()
    for _ in range(n):
        s.solve()
    whole = (time.perf_counter() - tick) / n
    phases = {k: v / n for k, v in s.timings.items()}
    linear = phases.get("factor", 0.0) + phases.get("solve", 0.0)
    out["solve_call"] = {"seconds": whole, "phases_seconds": phases,
                         "ratio_to_linear_solve": whole / linear}

    def whole_matrix():
        s.A.zeroEntries()
        fpetsc.assemble_matrix(s.A, s.a)
        s.A.assemble()

    blocks = {}
    for i, row in enumerate(s.a):
        for j, form in enumerate(row):
            if form is None:
                continue
            M = fpetsc.create_matrix(form)

            def one(M=M, form=form):
                M.zeroEntries()
                fpetsc.assemble_matrix(M, form)
                M.assemble()

            blocks[f"{i}{j}"] = {"petsc_seconds": mean_seconds(one, n),
                                 "nonzeros": int(M.getInfo()["nz_used"])}
            M.destroy()
    C = fem.assemble_matrix(s.a[0][0])

    def native():
        C.set_value(0.0)
        fem.assemble_matrix(C, s.a[0][0])

    blocks["00"]["native_csr_seconds"] = mean_seconds(native, n)
    out["assembly"] = {
        "blocked_matrix_seconds": mean_seconds(whole_matrix, n), "blocks": blocks,
        "blocks_sum_seconds": sum(b["petsc_seconds"] for b in blocks.values()),
        "rigid_columns_seconds": mean_seconds(s._rigid_columns, n),
        "csr_values_seconds": mean_seconds(s.A.getValuesCSR, n)}
    print(json.dumps(out, indent=1))
    args.json.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
