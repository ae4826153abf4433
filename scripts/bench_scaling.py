"""Strong scaling of the time step on 1 and 2 ranks (MPI + PETSc/MUMPS), with a model for more.

The runs and the Amdahl model: membrane_fem.bench.scaling.

Writes ``--json`` (default results/benchmarks/bench_scaling.json, other meshes' entries kept;
the tracked table: ``--json docs/benchmarks/bench_scaling.json``). Usage:
    ./mf python scripts/bench_scaling.py [--meshes 12208,50000] [--steps 4] [--json FILE]
Needs the machine to itself (one rank per core).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import scaling

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "benchmarks" / "bench_scaling.json"  # default --json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", default="12208,50000")
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--json", type=Path, default=OUT,
                    help=f"output, its other meshes kept (default {OUT})")
    args = ap.parse_args()
    scaling.main([int(v) for v in args.meshes.split(",")], args.steps, args.json)


if __name__ == "__main__":
    main()
