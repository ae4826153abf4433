"""Contact cost against vertex count on near-contact shapes -> JSON (``--json``).

The folded-sphere shape and the two cutoffs: membrane_fem.bench.contact.

Usage: ./mf python scripts/bench_contact.py [--sizes 3230 6000 12208 25000 50000] [--repeat 3]
        [--json results/benchmarks/bench_contact.json]
(the tracked table: ``--json docs/benchmarks/bench_contact.json``)
       ./mf python scripts/bench_contact.py --checkpoint RUN [--depths 1 2] --json FILE
(fresh and held evaluations on a run's checkpoint: membrane_fem.bench.contact.held_cost)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import contact

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "benchmarks" / "bench_contact.json"  # default --json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[3230, 6000, 12208, 25000, 50000])
    ap.add_argument("--fixed-max", type=int, default=12208,
                    help="largest mesh for the fixed r_c = 0.15 R series")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, default=OUT, help=f"output (default {OUT})")
    ap.add_argument("--checkpoint", type=Path, default=None,
                    help="RUN: time fresh and held evaluations on its checkpoint instead")
    ap.add_argument("--depths", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    if args.checkpoint is not None:
        contact.held_cost(args.checkpoint, args.depths, args.repeat, args.json)
        return
    contact.main(args.sizes, args.fixed_max, args.repeat, args.json)


if __name__ == "__main__":
    main()
