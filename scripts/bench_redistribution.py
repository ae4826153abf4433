"""What tangential redistribution costs and buys: runs compared over one window.

For each run (``LABEL=FOLDER``) over the rows with t >= ``--t0`` (all rows by default) to its
last row: t_f (a frame, and interpolated), steps, passes kept and undone, the checkpoints it
went on from, element quality and the budget (membrane_fem.bench.redistribution).

Usage:
    ./mf python scripts/bench_redistribution.py always=results/a gated=results/b
        [--t0 0.675] [--json docs/benchmarks/bench_redistribution.json] [--figure FILE.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import redistribution


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", help="LABEL=FOLDER")
    p.add_argument("--t0", type=float, default=None, help="start of the window (default: 0)")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--figure", type=Path, default=None,
                   help="neck radius, steps and E_b beyond its rate against t, per run")
    args = p.parse_args()
    runs = {}
    for item in args.runs:
        label, sep, folder = item.partition("=")
        if not sep:
            p.error(f"expected LABEL=FOLDER, got {item!r}")
        runs[label] = Path(folder)
    command = ("./mf python scripts/bench_redistribution.py " + " ".join(args.runs)
               + (f" --t0 {args.t0}" if args.t0 is not None else ""))
    redistribution.main(runs, args.t0, args.json, args.figure, command)


if __name__ == "__main__":
    main()
