"""Stability stress sweep: Gamma, time step, mesh and noise amplitude pushed to their limits.

Each case is a real ``membrane-fem run`` of white noise for ``--steps`` nominal steps, with the
step limiter on or off; its outcome is finished, stopped, refused or blew up
(membrane_fem.bench.stress).

Writes ``--json`` (default results/benchmarks/stress.json) and the table into the stress section
of ``--doc`` (default results/robustness_stress.md, created if missing); the tracked files only
with ``--json docs/benchmarks/stress.json --doc docs/robustness.md``.

Usage: ./mf python scripts/stress.py [--quick] [--steps 30] [--timeout 1800] [--merge]
        [--json FILE] [--doc FILE.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import stress

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "benchmarks" / "stress.json"  # default --json
DOC = ROOT / "results" / "robustness_stress.md"  # default --doc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="meshes up to 3230 vertices only")
    ap.add_argument("--steps", type=int, default=30, help="nominal steps per run")
    ap.add_argument("--timeout", type=float, default=1800.0)
    ap.add_argument("--merge", action="store_true",
                    help="keep the runs already in the --json file (same --steps) "
                         "and run only the missing cases")
    ap.add_argument("--json", type=Path, default=OUT, help=f"runs (default {OUT})")
    ap.add_argument("--doc", type=Path, default=DOC,
                    help=f"Markdown file whose stress section is replaced (default {DOC})")
    args = ap.parse_args()
    stress.main(args.quick, args.steps, args.timeout, args.merge, args.json, args.doc)


if __name__ == "__main__":
    main()
