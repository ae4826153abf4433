"""The power budget of a run in one panel per regime (buckling, smoothing, folding), as the paper's
Fig. 3.

Plotted: D, dE_b/dt, -dE_p/dt, -dE_c/dt and the residual, one panel per regime the run reached
(one "whole run" panel without regimes); the JSON gives each panel's closure and the closure
after the initial transient (membrane_fem.figures.power).

Usage: ./mf python scripts/fig_power.py RUN [--out FILE.png] [--json FILE.json]
(default figure RUN/power_budget.png; no JSON unless --json)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.figures import power


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="figure (default RUN/power_budget.png)")
    ap.add_argument("--json", type=Path, default=None, help="summary JSON (default: none)")
    args = ap.parse_args()
    power.main(args.run, args.out, args.json)


if __name__ == "__main__":
    main()
