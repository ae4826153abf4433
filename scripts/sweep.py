"""Sweeps over Gamma: one run folder per value, resumable, usable as a cluster job array.

    ./mf python scripts/sweep.py run SCENE --gammas 0.5,1,1.5,2,3 --out DIR [--ranks N]
        [--index I] [--t-end-scale T] [--dt-scale S] [--set key=value ...]
    ./mf python scripts/sweep.py collect DIR [--json FILE] [--figure FILE.png]

``run`` starts (or resumes) ``DIR/gamma_<G>`` for each Gamma (``--index``: only the I-th);
``collect`` tabulates every ``gamma_*`` folder's regimes, t_f and growth rates with power-law
fits over Gamma (membrane_fem.sweep).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from membrane_fem import sweep


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    r = sub.add_parser("run")
    r.add_argument("scene")
    r.add_argument("--gammas", required=True)
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--ranks", type=int, default=1)
    r.add_argument("--index", type=int, default=None)
    r.add_argument("--t-end-scale", type=float, default=None)
    r.add_argument("--dt-scale", type=float, default=1.0,
                   help="time.dt = this x the paper's 0.0012 / Gamma^2 (unless --set time.dt)")
    r.add_argument("--set", action="append", default=[])
    c = sub.add_parser("collect")
    c.add_argument("out", type=Path)
    c.add_argument("--json", type=Path, default=None)
    c.add_argument("--figure", type=Path, default=None)
    c.add_argument("--keys", default="t_b,smoothing_duration,cup_duration,folding_duration",
                   help="time scales to draw (e.g. only t_b for runs that end after buckling)")
    args = ap.parse_args()
    if args.what == "collect":
        return sweep.collect_main(args.out, args.json, args.figure, args.keys.split(","))
    return sweep.run(args.scene, [float(g) for g in args.gammas.split(",")], args.out,
                     ranks=args.ranks, index=args.index, t_end_scale=args.t_end_scale,
                     dt_scale=args.dt_scale, sets=args.set)


if __name__ == "__main__":
    sys.exit(main())
