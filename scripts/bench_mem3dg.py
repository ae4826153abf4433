"""Bending energy and bending force: Mem3DG (pymem3dg) against the DDG baseline, same P1 meshes.

The meshes, conventions and timing: membrane_fem.bench.mem3dg.

Writes ``--out`` (default results/benchmarks/bench_mem3dg.json, nothing with --quick unless
given; the tracked table: ``--out docs/benchmarks/bench_mem3dg.json``).
Usage: ./mf python scripts/bench_mem3dg.py [--quick] [--no-fem] [--frame NPZ] [--out JSON]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.bench import mem3dg

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "benchmarks" / "bench_mem3dg.json"  # default --out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="412 and 800 vertices only (writes JSON only with --out)")
    ap.add_argument("--no-fem", action="store_true", help="skip the FEM spheroid energies")
    ap.add_argument("--frame", type=Path, default=None,
                    help="P2 frame (.npz with x, cells) for the buckled shape "
                         "(default: the last frame of a collapse run, if any)")
    ap.add_argument("--out", type=Path, default=None, help=f"JSON path (default {OUT})")
    args = ap.parse_args()
    out = args.out if args.out is not None else (None if args.quick else OUT)
    mem3dg.main(args.quick, args.no_fem, args.frame, out)


if __name__ == "__main__":
    main()
