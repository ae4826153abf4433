"""t_b against Gamma for several noise amplitudes, two meshes and no noise (Fig. 5, t_b part).

Reads the JSON tables of ``scripts/sweep.py collect`` (``--sweeps "label=FILE;label=FILE..."``;
the first k must be the same mesh with the k amplitudes ``--amplitudes A1,...,Ak``) and writes
the two-panel figure and a JSON of sigma_max times the t_b differences of consecutive
amplitudes against ln(A_k / A_k+1), the third sweep predicted from the first two, and the
noise-free sweeps against each other and the noisy ones (membrane_fem.figures.tb).

Usage:
    ./mf python scripts/fig_tb.py [--sweeps ...] [--amplitudes 1e-3,1e-5,1e-7,1e-9] \\
        [--figure results/figures/timescales_tb.png] \\
        [--json results/benchmarks/timescales_tb_amplitude.json]
(the tracked files: ``--figure docs/figures/timescales_tb.png --json
docs/benchmarks/timescales_tb_amplitude.json``; the default ``--sweeps`` read docs/benchmarks)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem.figures import tb

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweeps", default=tb.DEFAULT)
    ap.add_argument("--amplitudes", default="1e-3,1e-5,1e-7,1e-9")
    ap.add_argument("--figure", type=Path,
                    default=ROOT / "results" / "figures" / "timescales_tb.png")
    ap.add_argument("--json", type=Path,
                    default=ROOT / "results" / "benchmarks" / "timescales_tb_amplitude.json")
    args = ap.parse_args()
    tb.main(args.sweeps, args.amplitudes, args.figure, args.json)


if __name__ == "__main__":
    main()
