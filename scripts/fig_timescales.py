"""The paper's Fig. 5: buckling and smoothing times against Gamma with fitted exponents.

Reads tables of ``scripts/sweep.py collect``: ``--tb`` for t_b and ``--ts`` for the smoothing
duration t_s - t_b (bars over the nine detector choices) and the cup duration; ``--tf``
(``scripts/fig_folding.py``'s JSON) adds t_f and t_f - t_cup of the single-necked runs,
``--tf-mesh`` (``scripts/tf_mesh.py``'s JSON) t_f extrapolated to h -> 0 and predicted on the
paper's mesh (membrane_fem.figures.timescales).

Usage:
    ./mf python scripts/fig_timescales.py \\
        [--tb docs/benchmarks/timescales_tb_3230_sphere.json] \\
        [--ts docs/benchmarks/timescales_ts_800.json] \\
        [--tf docs/benchmarks/folding_800_gate.json] [--tf-mesh docs/benchmarks/tf_mesh.json] \\
        [--figure results/figures/timescales.png] [--json results/benchmarks/timescales.json]
(the inputs default to the tracked tables; the tracked outputs only with ``--figure
docs/figures/timescales.png --json docs/benchmarks/timescales.json``)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.figures import timescales

ROOT = Path(__file__).resolve().parents[1]
B = ROOT / "docs" / "benchmarks"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tb", type=Path, default=B / "timescales_tb_3230_sphere.json")
    ap.add_argument("--ts", type=Path, default=B / "timescales_ts_800.json")
    ap.add_argument("--tf", type=Path, default=B / "folding_800_gate.json")
    ap.add_argument("--tf-mesh", type=Path, default=B / "tf_mesh.json")
    ap.add_argument("--figure", type=Path, default=ROOT / "results" / "figures" / "timescales.png")
    ap.add_argument("--json", type=Path,
                    default=ROOT / "results" / "benchmarks" / "timescales.json")
    args = ap.parse_args()
    timescales.main(args.tb, args.ts, args.tf, args.tf_mesh, args.figure, args.json)


if __name__ == "__main__":
    main()
