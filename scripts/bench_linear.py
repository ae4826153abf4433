"""The linear solvers against mesh size and step: iterations, time per step, peak memory.

The runs: membrane_fem.bench.linear. Writes ``--json`` (default
results/benchmarks/bench_linear.json; the tracked table: docs/benchmarks/bench_linear.json).
Usage:
    ./mf python scripts/bench_linear.py iterations --meshes 800,3230,12208 --dt-factors 1,10
    ./mf python scripts/bench_linear.py cost --meshes 3230,12208 --solvers lu,lagged,iterative
    ./mf python scripts/bench_linear.py iterations --meshes 3230 --dt-factors 1,10 \
        --petsc "-mf_stokes_fieldsplit_s_fieldsplit_v_pc_gamg_agg_nsmooths 2" --label ns2
Needs the machine to itself.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import linear

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "benchmarks" / "bench_linear.json"  # default --json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=("iterations", "cost"))
    ap.add_argument("--meshes", default="800,3230,12208")
    ap.add_argument("--solvers", default="iterative", help="lu,lagged,iterative")
    ap.add_argument("--steps", type=int, default=None, help="default: 1 (iterations), 3 (cost)")
    ap.add_argument("--dt-factors", default="1", help="steps as multiples of the paper's 0.0012")
    ap.add_argument("--ranks", type=int, default=1)
    ap.add_argument("--json", type=Path, default=OUT, help=f"output (default {OUT})")
    ap.add_argument("--petsc", default="", help="PETSc options for every run, e.g. "
                    "'-mf_stokes_fieldsplit_s_fieldsplit_v_pc_gamg_agg_nsmooths 2'")
    ap.add_argument("--label", default="", help="appended to the JSON keys (with --petsc)")
    args = ap.parse_args()
    steps = args.steps or (1 if args.kind == "iterations" else 3)
    linear.main(args.kind, [int(v) for v in args.meshes.split(",")], args.solvers.split(","),
                steps, [float(v) for v in args.dt_factors.split(",")], args.ranks, args.json,
                tuple(args.petsc.split()), args.label)


if __name__ == "__main__":
    main()
