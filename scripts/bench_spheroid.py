"""Bending energy of spheroids: FEM (curvature degree 1 and 2), the DDG baseline, Mem3DG.

Writes ``--json`` (default results/benchmarks/bench_spheroid.json; the tracked table: ``--json
docs/benchmarks/bench_spheroid.json``; nothing with --quick).
Usage: ./mf python scripts/bench_spheroid.py [--quick] [--json FILE]
(the reference and the timing: membrane_fem.bench.spheroid)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import spheroid

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "benchmarks" / "bench_spheroid.json"  # default --json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="412 and 800 vertices only")
    ap.add_argument("--json", type=Path, default=OUT, help=f"output (default {OUT})")
    args = ap.parse_args()
    spheroid.main(args.quick, args.json)


if __name__ == "__main__":
    main()
