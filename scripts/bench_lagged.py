"""Lagged factorisation against fresh LU every step: amortised cost and trajectory difference.

The cases and what is reported: membrane_fem.bench.lagged.

Writes ``--json`` (default results/benchmarks/bench_lagged.json; the tracked table: ``--json
docs/benchmarks/bench_lagged.json``; nothing with --quick).
Usage: ./mf python scripts/bench_lagged.py [--quick] [--json FILE]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import lagged

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "benchmarks" / "bench_lagged.json"  # default --json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one 800-vertex case")
    ap.add_argument("--json", type=Path, default=OUT, help=f"output (default {OUT})")
    args = ap.parse_args()
    lagged.main(args.quick, args.json)


if __name__ == "__main__":
    main()
