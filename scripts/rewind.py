"""A copy of a run folder that resumes from one of its written frames (membrane_fem.resume.rewind).

Usage:
    ./mf python scripts/rewind.py RUN --frame K --out NEW
    ./mf run --resume NEW --set contact.depth=2     # any key a resume may change
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.resume import rewind


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--frame", type=int, required=True, help="the frame index (frames.csv)")
    ap.add_argument("--out", type=Path, required=True, help="the new run folder")
    a = ap.parse_args()
    rewind(a.run, a.frame, a.out)


if __name__ == "__main__":
    main()
