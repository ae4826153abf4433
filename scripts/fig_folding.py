"""Folding to the mesh resolution: neck radius against time for runs that fold, with t_f.

For each run folder: the neck radius of every frame, h, the remeshes, t_cup, t_f (also at
1.15 h) and three folding durations, with their power-law fits against Gamma over all runs and
over the single-necked ones (membrane_fem.figures.folding).

Usage:
    ./mf python scripts/fig_folding.py RUN [RUN ...] \\
        [--figure results/figures/folding.png] [--json results/benchmarks/folding.json] \\
        [--neck-method surface|nodes] [--columns N] [--fit-range LO,HI]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.figures import folding

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--figure", type=Path, default=ROOT / "results" / "figures" / "folding.png")
    ap.add_argument("--json", type=Path, default=ROOT / "results" / "benchmarks" / "folding.json")
    ap.add_argument("--neck-method", choices=("surface", "nodes"), default="surface",
                    help="analysis.neck_radius's method (nodes: the mesh-edge rim, "
                         "docs/benchmarks/folding_nodes.json)")
    ap.add_argument("--fit-range", action="append", default=[],
                    help="LO,HI: also fit the single-necked runs with LO <= Gamma <= HI "
                         "(repeatable)")
    ap.add_argument("--columns", type=int, default=0,
                    help="last-frame panels per row (default: all in one row)")
    args = ap.parse_args()
    folding.main(args.runs, args.figure, args.json, args.neck_method, args.fit_range,
                 args.columns)


if __name__ == "__main__":
    main()
