"""What each skip saves: per-step cost of the optional work a scene may switch off.

The cases: membrane_fem.bench.skips.

Writes ``--json`` (default results/benchmarks/bench_skips.json; the tracked table: ``--json
docs/benchmarks/bench_skips.json``).
Usage: ./mf python scripts/bench_skips.py [--vertices N] [--json FILE]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import skips

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "benchmarks" / "bench_skips.json"  # default --json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=3230)
    ap.add_argument("--json", type=Path, default=OUT, help=f"output (default {OUT})")
    args = ap.parse_args()
    skips.main(args.vertices, args.json)


if __name__ == "__main__":
    main()
