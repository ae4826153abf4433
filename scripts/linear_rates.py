"""Linear-theory check of the core solver (writes JSON; the same cases the tests assert).

Usage: ./mf python scripts/linear_rates.py [--out results/benchmarks/linear_rates.json]
(the tracked table: ``--out docs/benchmarks/linear_rates.json``)

``--guard``: the accuracy guard's measurements (docs/robustness.md, "Steps too long for the
physics"):
./mf python scripts/linear_rates.py --guard --out docs/benchmarks/dt_guard.json
--doc docs/robustness.md

``--permeation``: the same checks with finite permeability (docs/formulation.md, "With
permeability"):
./mf python scripts/linear_rates.py --permeation --out docs/benchmarks/linear_rates_permeation.json

The cases: membrane_fem.bench.linear_rates.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import linear_rates


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("results/benchmarks/linear_rates.json"))
    ap.add_argument("--guard", action="store_true", help="the accuracy guard's measurements")
    ap.add_argument("--doc", type=Path, default=None,
                    help="with --guard: the page whose dt-guard table is rewritten")
    ap.add_argument("--permeation", action="store_true",
                    help="the rates with finite permeability")
    args = ap.parse_args()
    linear_rates.main(args.out, args.doc, guard_run=args.guard, permeation=args.permeation)


if __name__ == "__main__":
    main()
