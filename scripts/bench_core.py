"""Core-solver benchmark (writes JSON; not a test).

1. Per-step wall time split into curvature (mass solve), assembly, LU factorisation, triangular
   solve and the rest, on the paper's meshes.
2. Error against run time of the Gamma = 0, l = 2 decay rate across meshes, time steps and
   curvature degrees (membrane_fem.bench.core).

Usage: ./mf python scripts/bench_core.py [--quick] [--out results/benchmarks/bench_core.json]
(the tracked table: ``--out docs/benchmarks/bench_core.json``)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import core


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="small meshes only")
    ap.add_argument("--out", type=Path, default=Path("results/benchmarks/bench_core.json"))
    ap.add_argument("--only", choices=("split", "decay"), default=None,
                    help="run one part and merge it into an existing --out")
    args = ap.parse_args()
    core.main(args.quick, args.out, args.only)


if __name__ == "__main__":
    main()
