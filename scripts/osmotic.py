"""The studies beyond the paper: arrest by trapped solute and t_b against permeability.

    ./mf python scripts/osmotic.py arrest-run SCENE --gammas 0.5,1,2 --vstars 0.6,0.75,0.9
        --out DIR [--t-end-scale T] [--set key=value ...]
    ./mf python scripts/osmotic.py arrest-collect DIR [--json FILE] [--figure V.png]
        [--shapes SHAPES.png]
    ./mf python scripts/osmotic.py permeation-run SCENE --gamma 1 --permeabilities 0.01,...,inf
        --out DIR [--set key=value ...]
    ./mf python scripts/osmotic.py permeation-collect DIR [--json FILE] [--figure FILE.png]

Run folders are resumable job folders (membrane_fem.sweep); a finished one is skipped.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from membrane_fem import osmotic_studies as st


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    a = sub.add_parser("arrest-run")
    a.add_argument("scene")
    a.add_argument("--gammas", type=_floats, required=True)
    a.add_argument("--vstars", type=_floats, required=True)
    a.add_argument("--out", type=Path, required=True)
    a.add_argument("--t-end-scale", type=float, default=None,
                   help="time.t_end = this / Gamma^2 (unless --set time.t_end)")
    a.add_argument("--set", action="append", default=[])
    p = sub.add_parser("permeation-run")
    p.add_argument("scene")
    p.add_argument("--gamma", type=float, required=True)
    p.add_argument("--permeabilities", type=_floats, required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--set", action="append", default=[])
    for name in ("arrest-collect", "permeation-collect"):
        c = sub.add_parser(name)
        c.add_argument("out", type=Path)
        c.add_argument("--json", type=Path, default=None)
        c.add_argument("--figure", type=Path, default=None)
        if name == "arrest-collect":
            c.add_argument("--shapes", type=Path, default=None)
    args = ap.parse_args()
    if args.what == "arrest-run":
        return st.arrest_run(args.scene, args.gammas, args.vstars, args.out,
                             t_end_scale=args.t_end_scale, sets=args.set)
    if args.what == "permeation-run":
        return st.permeation_run(args.scene, args.gamma, args.permeabilities, args.out,
                                 sets=args.set)
    if args.what == "arrest-collect":
        table = st.arrest_collect(args.out)
        if args.figure:
            st.arrest_figure(table, args.figure, shapes=args.shapes)
    else:
        table = st.permeation_collect(args.out)
        if args.figure:
            st.permeation_figure(table, args.figure)
    text = json.dumps(table, indent=2)
    if args.json:
        args.json.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
