"""Run every bad input we know of through the CLI; write what it says as a Markdown table.

Each case is run for real (a subprocess of ``membrane-fem run``); the table records the exit code
and the first error line. The cases are those of tests/test_cli.py (membrane_fem.testing) and
tests/test_checkpoint.py, so the table and the tests cannot drift apart
(membrane_fem.bench.bad_inputs).

The table replaces the section between the bad-inputs markers of ``--doc`` (default
results/robustness_bad_inputs.md, created with only that section if missing); the tracked
table in docs/robustness.md is rewritten only with ``--doc docs/robustness.md``.

Usage: ./mf python scripts/bad_inputs.py [--doc FILE.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import bad_inputs

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "results" / "robustness_bad_inputs.md"  # default --doc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--doc", type=Path, default=DOC,
                    help=f"Markdown file whose bad-inputs section is replaced (default {DOC})")
    args = ap.parse_args()
    bad_inputs.main(args.doc)


if __name__ == "__main__":
    main()
