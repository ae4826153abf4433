"""Work-precision: error against wall time for FEM and the DDG baseline, in one run.

Panels (``--figure``, default results/figures/work_precision.png; numbers in ``--json``, default
results/benchmarks/work_precision.json; the tracked files need ``--figure
docs/figures/work_precision.png --json docs/benchmarks/work_precision.json``): (i) Gamma = 0
decay rates, (ii) the Gamma = 1 growth rate, (iii) spheroid E_b (membrane_fem.bench.
work_precision). ``--spheroid-only`` redoes panel (iii) and keeps (i) and (ii) from ``--keep``.

Usage: ./mf python scripts/work_precision.py [--quick] [--panels decay,growth,spheroid]
        [--json FILE] [--figure FILE.png] [--keep FILE]
(panels not run are kept from ``--keep``: default the ``--json`` file if it exists, else the
tracked docs/benchmarks/work_precision.json, which is only read)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import work_precision

ROOT = Path(__file__).resolve().parents[1]
OUT_JSON = ROOT / "results" / "benchmarks" / "work_precision.json"  # default --json
OUT_FIG = ROOT / "results" / "figures" / "work_precision.png"  # default --figure
TRACKED_JSON = work_precision.TRACKED_JSON  # read (--keep) only


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="412 and 800 vertices only")
    ap.add_argument("--panels", default="decay,growth,spheroid",
                    help="panels to run (the others are kept from the existing JSON; "
                         "'none': only the ratios and the figure)")
    ap.add_argument("--spheroid-only", action="store_true", help="the same as --panels spheroid")
    ap.add_argument("--json", type=Path, default=OUT_JSON, help=f"numbers (default {OUT_JSON})")
    ap.add_argument("--figure", type=Path, default=OUT_FIG, help=f"figure (default {OUT_FIG})")
    ap.add_argument("--keep", type=Path, default=None,
                    help="JSON the panels not run are taken from (default: --json if it exists, "
                         f"else {TRACKED_JSON})")
    args = ap.parse_args()
    panels = {"spheroid"} if args.spheroid_only else set(args.panels.split(",")) - {"none"}
    if not panels <= set(work_precision.PANELS):
        ap.error(f"unknown panel in {args.panels!r}")
    work_precision.main(args.quick, panels, args.json, args.figure, args.keep)


if __name__ == "__main__":
    main()
