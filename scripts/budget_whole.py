"""The power budget over a whole run, interval by interval, in both of its forms.

For each interval of ``--edges`` (default: 0, t_b, t_s where the run has them, and its last
row) and for the whole run: the instantaneous form (max |residual|, int |residual| dt /
int D dt), the integral form (each energy's change minus the integral of its rate, the
unaccounted energy) and the residual with E_c's own rate; remeshes and resumes are listed
(membrane_fem.bench.budget_whole). ``--figure`` draws D, |residual| and the running
unaccounted energy per term.

Usage:
    ./mf python scripts/budget_whole.py RUN [--edges 0,0.06,0.41,0.675] [--json FILE]
        [--figure FILE.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import budget_whole


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--edges", default=None, help="interval edges in t (comma-separated)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args()
    budget_whole.main(args.run, args.edges, args.json, args.figure)


if __name__ == "__main__":
    main()
