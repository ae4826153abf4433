"""Where a step's time goes beside the linear solve: assembly by block, curvature, bordering.

What is measured, for both assembly paths (``solver.assembly``): membrane_fem.bench.assembly.

Writes results/benchmarks/bench_assembly.json (the tracked table: ``--json
docs/benchmarks/bench_assembly.json``). Usage:
    ./mf python scripts/bench_assembly.py [--vertices 3230] [--repeat 3] [--steps 20] [--json F]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import assembly

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=3230)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steps", type=int, default=20, help="steps of the lagged-LU runs")
    ap.add_argument("--json", type=Path,
                    default=ROOT / "results" / "benchmarks" / "bench_assembly.json")
    args = ap.parse_args()
    assembly.main(args.vertices, args.repeat, args.steps, args.json)


if __name__ == "__main__":
    main()
