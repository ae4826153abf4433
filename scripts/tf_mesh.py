"""Mesh convergence of folding: the neck's narrowing on several meshes, for one Gamma and seed.

Reads the run summaries that ``scripts/fig_folding.py`` writes and compares, per case, the same
run on several meshes: t_b, t_cup, the times the final narrowing passes ``--radii`` and t_f;
three-mesh Richardson (observed order), two-mesh extrapolation over an order band (``--order
LO,HI``, default the orders the three-mesh cases observed), each time on the ``--predict`` mesh
(default 3230, the paper's), a backtest and t ~ Gamma^k fits over the single-necked cases
(membrane_fem.analysis.mesh_convergence, membrane_fem.figures.tf_mesh).

Usage (each RUN is CASE,VERTICES,JSON,FOLDER: a label, the mesh's vertex count, a fig_folding
JSON and the run's folder as recorded in it):
    ./mf python scripts/tf_mesh.py RUN [RUN ...] [--radii 0.4,0.3,0.2,0.15] [--order LO,HI] \\
        [--predict 3230] [--figure results/figures/tf_mesh.png] \\
        [--json results/benchmarks/tf_mesh.json]
(the tracked files only with ``--figure docs/figures/tf_mesh.png --json
docs/benchmarks/tf_mesh.json``)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.figures import tf_mesh

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="CASE,VERTICES,JSON,FOLDER")
    ap.add_argument("--radii", default="0.4,0.3,0.2,0.15")
    ap.add_argument("--order", default=None,
                    help="LO,HI: the order band of the two-mesh extrapolation (default: the "
                    "orders the three-mesh cases observed)")
    ap.add_argument("--predict", type=int, default=3230,
                    help="VERTICES: the mesh to predict each time on from its fitted t(h) "
                    "(default: 3230, the paper's mesh)")
    ap.add_argument("--figure", type=Path, default=ROOT / "results" / "figures" / "tf_mesh.png")
    ap.add_argument("--json", type=Path, default=ROOT / "results" / "benchmarks" / "tf_mesh.json")
    args = ap.parse_args()
    tf_mesh.main(args.runs, [float(v) for v in args.radii.split(",")], args.order,
                 args.predict, args.figure, args.json)


if __name__ == "__main__":
    main()
