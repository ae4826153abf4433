"""Growth rates from noise against linear theory (the paper's Fig. 2), from a Gamma sweep.

Presets (membrane_fem.figures.growth):

    ./mf python scripts/fig_growth.py --preset quick   # 800 vertices, l <= 10 (minutes)
    ./mf python scripts/fig_growth.py --preset full    # 12208 vertices, l <= 16 (hours)
    ./mf python scripts/fig_growth.py --preset full --gammas 2 --t-end-scale 0.05 --dt-scale 0.5
                                                       # the time-error check (docs/analysis.md)

Runs go to results/growth_<preset>/gamma_<G> (resumable, scripts/sweep.py); the figure to
``--figure`` (default results/figures/growth_rates_<preset>.png) and the table to ``--json``
(default results/benchmarks/growth_rates_<preset>.json; the tracked files need ``--figure
docs/figures/growth_rates_<preset>.png --json docs/benchmarks/growth_rates_<preset>.json``).
``--collect`` skips the runs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from membrane_fem.figures import growth


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", choices=sorted(growth.PRESETS), default="quick")
    ap.add_argument("--gammas", default=growth.GAMMAS)
    ap.add_argument("--ranks", type=int, default=1)
    ap.add_argument("--t-end-scale", type=float, default=0.06,
                    help="t_end = this / Gamma^2 (0.06: about five e-foldings of the dominant "
                         "mode; the full preset's Gamma = 2 and 3 used 0.05, see docs)")
    ap.add_argument("--dt-scale", type=float, default=1.0,
                    help="dt = this x the paper's 0.0012 / Gamma^2 (a time-error check; runs, "
                         "table and figure get a _dt<scale> suffix unless it is 1)")
    ap.add_argument("--collect", action="store_true", help="only collect existing runs")
    ap.add_argument("--figure", type=Path, default=None,
                    help="figure (default results/figures/growth_rates_<preset>[_dt<scale>].png)")
    ap.add_argument("--json", type=Path, default=None,
                    help="table (default "
                         "results/benchmarks/growth_rates_<preset>[_dt<scale>].json)")
    args = ap.parse_args()
    return growth.main(args.preset, args.gammas, args.ranks, args.t_end_scale, args.dt_scale,
                       args.collect, args.figure, args.json)


if __name__ == "__main__":
    sys.exit(main())
