"""Where a run's time went, per regime and per phase (``profile.csv`` of a run folder).

    ./mf python scripts/profile_run.py RUN [--json results/benchmarks/profile.json] [--label NAME]

Splits the run at t_b, t_s and t_f (membrane_fem.profiling.report) and prints, per regime,
steps, rejected steps, solves, factorisations and the seconds of each phase; ``--json`` adds
the table as the entry ``--label`` (default: the folder's name).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from membrane_fem.profiling import PHASES, report


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--label", default=None)
    args = ap.parse_args()
    rep = report(args.run)
    print(f"t_b = {rep['t_b']}, t_s = {rep['t_s']}, t_f = {rep['t_f']} ({rep['status']})")
    head = ["regime", "t0", "t1", "steps", "rejected", "solves", "factor.", "wall s", *PHASES,
            "other"]
    print(" | ".join(head))
    for name, e in {**rep["regimes"], "whole": rep["whole"]}.items():
        cells = [name, f"{e['t0']:.4g}", f"{e['t1']:.4g}", str(e["steps"]),
                 str(int(e["steps_rejected"])), str(int(e["solves"])),
                 str(int(e["factorisations"])), f"{e['wall']:.0f}",
                 *(f"{e[k]:.0f}" for k in (*PHASES, "other"))]
        print(" | ".join(cells))
    if args.json is not None:
        data = json.loads(args.json.read_text()) if args.json.exists() else {}
        data[args.label or args.run.name] = rep
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(data, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
