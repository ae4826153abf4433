"""Explicit against linearly implicit contact (``contact.implicit``): steps, cost and chatter.

What is reported per case: membrane_fem.bench.implicit_contact.

Writes ``--json`` (default results/benchmarks/bench_implicit_contact.json; the tracked table:
``--json docs/benchmarks/bench_implicit_contact.json``), keeping the cases already in it.
Usage: ./mf python scripts/bench_implicit_contact.py [--quick] [--case NAME] [--json FILE]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import implicit_contact as ic

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "benchmarks" / "bench_implicit_contact.json"  # default --json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the 412-vertex case only")
    ap.add_argument("--case", choices=sorted(ic.CASES), help="one case")
    ap.add_argument("--json", type=Path, default=OUT,
                    help=f"output, its other cases kept (default {OUT})")
    args = ap.parse_args()
    cases = ic.QUICK if args.quick else ic.CASES
    if args.case:
        cases = {args.case: ic.CASES[args.case]}
    ic.main(cases, args.json, args.quick)


if __name__ == "__main__":
    main()
