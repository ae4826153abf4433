"""Time and space parts of a single-mode growth-rate error (writes JSON).

The same mode (Y_l0, amplitude 1e-4) grown at Gamma from the sphere on each mesh with each step
(extrapolated scheme, lagged LU, as the full growth preset): at fixed mesh the change with dt is
the time error (second order: the dt/2 run carries a quarter of it), at fixed dt the change with
the mesh is the space error. Used for the Gamma = 2, l = 7 rate of the full Fig. 2 preset
(docs/analysis.md).

Usage:
    ./mf python scripts/mode_error_split.py --gamma 2 --ls 6,7,8 --meshes 3230 \\
        --dts 3e-4,1.5e-4 --t-end 0.0108 --json docs/benchmarks/mode_error_split_g2.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from membrane_fem.bench.work_precision import fem_rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gamma", type=float, default=2.0)
    ap.add_argument("--ls", default="6,7,8")
    ap.add_argument("--meshes", default="3230")
    ap.add_argument("--dts", default="3e-4,1.5e-4")
    ap.add_argument("--t-end", type=float, default=0.0108,
                    help="end time; the fit skips the first sixth of the steps")
    ap.add_argument("--json", type=Path, required=True)
    args = ap.parse_args()
    old = json.loads(args.json.read_text()) if args.json.exists() else {"runs": []}
    runs = old["runs"]
    for nv in (int(v) for v in args.meshes.split(",")):
        for l in (int(v) for v in args.ls.split(",")):
            for dt in (float(v) for v in args.dts.split(",")):
                nsteps = round(args.t_end / dt)
                r = fem_rate(l, args.gamma, nv, dt, nsteps, nsteps // 6, 1e-4,
                             scheme="extrapolated")
                r["signed_rel_error"] = r["rate"] / r["theory"] - 1.0
                runs = [x for x in runs if (x["l"], x["vertices"], x["dt"], x["gamma"])
                        != (l, nv, dt, args.gamma)] + [r]
                print(json.dumps(r), flush=True)
                args.json.write_text(json.dumps({"runs": runs}, indent=2) + "\n")


if __name__ == "__main__":
    main()
