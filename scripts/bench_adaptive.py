"""Error-controlled steps against fixed steps on the collapse scene (issue: adaptive time steps).

    ./mf python scripts/bench_adaptive.py ADAPTIVE_RUN REFERENCE_RUN [REFERENCE_RUN ...]
        [--json results/benchmarks/bench_adaptive.json] [--label NAME] [--figure FILE.png]
        [--converged [--within 0.02] | --over-tolerance] [--series FILE.png] [--at T [T ...]]

Each argument is a finished run folder (``./mf run collapse --out ...``). For every reference:
steps, solves, wall time, t_b, t_s and E_b to the common end time against the adaptive run,
added as the entry ``--label`` to ``--json`` (default results/benchmarks/bench_adaptive.json;
the tracked table only with ``--json docs/benchmarks/bench_adaptive.json``). ``--figure``: the
frames nearest to the common end; ``--series``: E_b(t) and dt(t); ``--at``: E_b at given times.
``--converged``: fixed-step references, t_b and E_b extrapolated to dt -> 0 and the fixed step
of equal accuracy (``--within``); ``--over-tolerance``: error-controlled runs, extrapolated to
eps -> 0 (membrane_fem.bench.adaptive).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from membrane_fem.bench import adaptive


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("adaptive", type=Path)
    ap.add_argument("references", type=Path, nargs="+")
    ap.add_argument("--json", type=Path, default=Path("results/benchmarks/bench_adaptive.json"))
    ap.add_argument("--label", default=None)
    ap.add_argument("--figure", type=Path, default=None)
    ap.add_argument("--series", type=Path, default=None, help="E_b(t) and dt(t) of every run")
    ap.add_argument("--at", type=float, nargs="+", default=[], metavar="T",
                    help="also record E_b of every run at these times")
    ap.add_argument("--converged", action="store_true",
                    help="extrapolate t_b and E_b(end) over the fixed-step references' dt")
    ap.add_argument("--within", type=float, default=0.02,
                    help="relative accuracy of the fixed step of equal accuracy (--converged)")
    ap.add_argument("--over-tolerance", action="store_true",
                    help="all runs error-controlled: extrapolate t_b and E_b(end) to eps -> 0")
    args = ap.parse_args()
    if args.converged and args.over_tolerance:
        ap.error("--converged (fixed-step references) and --over-tolerance exclude each other")
    if not 0.0 < args.within < 1.0:
        ap.error(f"--within must be in (0, 1), got {args.within}")
    return adaptive.main(args.adaptive, args.references, json_path=args.json, label=args.label,
                         figure_path=args.figure, series_path=args.series, at=args.at,
                         converged=args.converged, within=args.within,
                         over_tolerance=args.over_tolerance)


if __name__ == "__main__":
    sys.exit(main())
