"""Power-budget closure against the error tolerance: the Gamma = 1 collapse through first contact.

Each tolerance eps runs the collapse scene (error-controlled, extrapolated scheme, implicit
contact) to ``--t-end``; closure = max |residual| / max D over the run, fitted as closure ~ eps^p
over the finest ``--fit`` tolerances. ``--fixed-dts`` adds fixed-step runs to ``--out``/fixed_<dt>
and compares the two at equal closure (``--steps-to`` T: also the fixed steps to T)
(membrane_fem.bench.budget).

Runs go to ``--out``/tol_<eps> (a finished run is reused); the numbers to ``--json`` (default
results/benchmarks/bench_budget.json), the residual over time to ``--figure`` (default
results/figures/budget_closure.png); the tracked files: ``--json docs/benchmarks/bench_budget.json
--figure docs/figures/budget_closure.png``.

Usage:
    ./mf python scripts/bench_budget.py [--tolerances 0.1,0.05,0.025] [--vertices 412]
        [--t-end 0.06] [--out results/budget_412i]
        [--fixed-dts 3e-4,1.5e-4,7.5e-5,3.75e-5] [--steps-to T] [--json F] [--figure F.png]
Needs one core for about 20 minutes (412 vertices), and as long again for the fixed steps.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from membrane_fem.bench import budget

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tolerances", default="0.1,0.05,0.025")
    ap.add_argument("--vertices", type=int, default=412)
    ap.add_argument("--t-end", type=float, default=0.06)
    ap.add_argument("--fit", type=int, default=3, help="fit over the finest N tolerances")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "budget_412i")
    ap.add_argument("--set", action="append", default=[], help="more scene keys for every run")
    ap.add_argument("--json", type=Path,
                    default=ROOT / "results" / "benchmarks" / "bench_budget.json")
    ap.add_argument("--figure", type=Path,
                    default=ROOT / "results" / "figures" / "budget_closure.png")
    ap.add_argument("--fixed-dts", default="", help="also fixed steps (comma list), no limiter")
    ap.add_argument("--steps-to", type=float, default=None,
                    help="also count the fixed steps to this time (default: --t-end)")
    args = ap.parse_args()
    return budget.main([float(e) for e in args.tolerances.split(",")], args.vertices,
                       args.t_end, args.fit, args.out, args.set, args.json, args.figure,
                       [float(d) for d in args.fixed_dts.split(",") if d], args.steps_to)


if __name__ == "__main__":
    sys.exit(main())
