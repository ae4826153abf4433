"""Cross-sections of a collapsing vesicle without and with self-contact (the paper's Fig. 4).

Reads the ``frames/NNNN.npz`` snapshots and ``frames.csv`` of two run folders and draws, for a
few common times, the intersection of the surface with one plane through the collapse axis
(membrane_fem.figures.contact_sections). Writes a PNG (default
results/figures/contact_sections.png; the tracked figure: ``--out
docs/figures/contact_sections.png``).

Usage:
    ./mf python scripts/contact_sections.py RUN_WITHOUT RUN_WITH [--times 0.03 0.04 ...] [--out F]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.figures import contact_sections

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("without", type=Path, help="run folder with contact.enabled = false")
    ap.add_argument("with_", type=Path, metavar="with", help="run folder with contact enabled")
    ap.add_argument("--times", type=float, nargs="+", default=None,
                    help="times to draw (default: four, from first contact to the end)")
    ap.add_argument("--out", type=Path,
                    default=ROOT / "results" / "figures" / "contact_sections.png")
    args = ap.parse_args()
    contact_sections.main(args.without, args.with_, args.times, args.out)


if __name__ == "__main__":
    main()
