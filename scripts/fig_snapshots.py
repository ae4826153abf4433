"""Snapshot rows of the collapse for several Gamma (the paper's Fig. 1), and the shape at the end.

Quick preset (800 vertices, error-controlled steps, end time 0.1 / Gamma^2); full preset: the
paper's protocol (3230 vertices, r_c = 0.15, the paper's fixed dt = 0.0012 / Gamma^2 under the
move limit; why not error control there: membrane_fem.figures.snapshots):

    ./mf python scripts/fig_snapshots.py --preset quick
    ./mf python scripts/fig_snapshots.py --preset full     # about an hour (62 min here)
    ./mf python scripts/fig_snapshots.py --preset full --collect   # only draw existing runs

Runs go to results/snapshots_<preset>/gamma_<G> (scripts/sweep.py: resumable); the figure to
``--figure`` (default results/figures/snapshots_<preset>.png) with, in each row, the frames
nearest to the times ``--times``, and the numbers (t_b, E_b at the end, the shapes' spectral
character and axial symmetry) to ``--json`` (default results/benchmarks/snapshots_<preset>.json;
the tracked files need ``--figure docs/figures/snapshots_<preset>.png --json
docs/benchmarks/snapshots_<preset>.json``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from membrane_fem.figures import snapshots


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", choices=sorted(snapshots.PRESETS), default="quick")
    ap.add_argument("--gammas", default=snapshots.GAMMAS)
    ap.add_argument("--times", default=None,
                    help="frames to show: fractions of each run's end time, or of its first "
                         "contact with the suffix tb (0.5tb: half of t_b); sorted per row. "
                         f"Default per preset: {snapshots.TIMES}")
    ap.add_argument("--collect", action="store_true")
    ap.add_argument("--figure", type=Path, default=None,
                    help="figure (default results/figures/snapshots_<preset>.png)")
    ap.add_argument("--json", type=Path, default=None,
                    help="numbers (default results/benchmarks/snapshots_<preset>.json)")
    args = ap.parse_args()
    return snapshots.main(args.preset, args.gammas, args.times, args.collect, args.figure,
                          args.json)


if __name__ == "__main__":
    sys.exit(main())
