"""DDG Stokes baseline (membrane_fem/ddg/): Gamma = 0 decay rates of l = 2 and l = 4 against the
linear theory on the gmsh P1 spheres, the sphere bending-energy convergence and the explicit
stability limit; writes results/benchmarks/ddg_rates.json, or ``--out FILE`` (the tracked table,
docs/benchmarks/ddg_rates.json, only when given: tables in docs/ddg.md).

    ./mf python scripts/ddg_rates.py            # ~6-9 min on one (shared) core
    ./mf python scripts/ddg_rates.py --quick    # 412 and 800 vertices only

The rate fits and windows: membrane_fem.bench.ddg_rates.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import ddg_rates

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="412 and 800 vertices only")
    ap.add_argument("--out", default=str(ROOT / "results" / "benchmarks" / "ddg_rates.json"))
    args = ap.parse_args()
    ddg_rates.main(args.quick, Path(args.out))


if __name__ == "__main__":
    main()
