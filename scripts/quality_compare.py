"""Lagrangian against redistributed mesh: element quality and bending energy over one scene.

Reads two run folders (timeseries.csv) of the same scene, one with ``mesh.redistribute = false``
and one with ``true``, and writes

* a figure: min element quality q(t) and E_b(t) of both (``--out``, default
  results/figures/redistribution_quality.png; the tracked one needs ``--out
  docs/figures/redistribution_quality.png``);
* a JSON summary: min quality of each run, the largest relative E_b difference before first
  contact, and where the Lagrangian run first falls below 0.3 (membrane_fem.figures.quality).

Usage: ./mf python scripts/quality_compare.py LAG ALE [--out FIG] [--json FILE] [--label TEXT]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.figures import quality

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("lag", type=Path)
    ap.add_argument("ale", type=Path)
    ap.add_argument("--out", type=Path,
                    default=ROOT / "results" / "figures" / "redistribution_quality.png")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--label", default="")
    args = ap.parse_args()
    quality.main(args.lag, args.ale, args.out, args.json, args.label)


if __name__ == "__main__":
    main()
