"""The buckling time t_b against Gamma for two noise amplitudes and two meshes (Fig. 5, t_b part).

Linear theory (docs/analysis.md): the fastest mode grows as A_0 e^(sigma_max t), so
t_b = ln(A_c / A_0) / sigma_max + (nonlinear rest), with sigma_max ~ Gamma^2. Two sweeps that
differ only in A_0 then differ by sigma_max * (t_b(A_2) - t_b(A_1)) = ln(A_1 / A_2) at every
Gamma, whatever A_c(Gamma) is; the fitted exponent of t_b itself is -2 only once ln(1/A_0)
dominates the Gamma dependence of ln A_c.

Reads the JSON tables of ``scripts/sweep.py collect`` (``--sweeps "label=FILE;label=FILE..."``;
the first two must be the same mesh with amplitudes ``--amplitudes A1,A2``) and writes the
two-panel figure and a JSON of the differences.

Usage:
    ./mf python scripts/fig_tb.py [--sweeps ...] [--amplitudes 1e-3,1e-5]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
B = ROOT / "docs" / "benchmarks"
DEFAULT = ";".join([f"800 vertices A = 1e-3={B / 'timescales_tb_800.json'}",
                    f"800 vertices A = 1e-5={B / 'timescales_tb_800_a1e-5.json'}",
                    f"3230 vertices A = 1e-3 (paper's dt)={B / 'timescales_tb_3230.json'}"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweeps", default=DEFAULT)
    ap.add_argument("--amplitudes", default="1e-3,1e-5")
    ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" / "timescales_tb.png")
    ap.add_argument("--json", type=Path, default=B / "timescales_tb_amplitude.json")
    args = ap.parse_args()
    sweeps = [item.rsplit("=", 1) for item in args.sweeps.split(";")]
    tables = {label: json.loads(Path(f).read_text()) for label, f in sweeps}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9, 3.6))
    for (label, table), marker in zip(tables.items(), "osd^v", strict=False):
        pts = sorted((r["gamma"], r["t_b"]) for r in table["runs"] if r.get("t_b"))
        g, t = np.array(pts).T
        fit = table["fits"]["t_b"]
        ax.loglog(g, t, marker, label=f"{label}: $\\Gamma^{{{fit['exponent']:.2f} \\pm "
                                      f"{fit['stderr']:.2f}}}$")
        ax.loglog(g, fit["prefactor"] * g ** fit["exponent"], "--", lw=0.8, color="0.5")
    gg = np.geomspace(0.5, 3, 20)
    ax.loglog(gg, 0.06 * gg ** -2.0, ":", color="k", label=r"$\Gamma^{-2}$")
    ax.set_xlabel(r"$\Gamma$")
    ax.set_ylabel(r"$t_b / t_c$")
    ax.legend(fontsize=7)

    a1, a2 = (float(a) for a in args.amplitudes.split(","))
    (l1, t1), (l2, t2) = list(tables.items())[:2]
    by1 = {r["gamma"]: r for r in t1["runs"] if r.get("t_b")}
    by2 = {r["gamma"]: r for r in t2["runs"] if r.get("t_b")}
    common = sorted(set(by1) & set(by2))
    diff = [{"gamma": g, "t_b_1": by1[g]["t_b"], "t_b_2": by2[g]["t_b"],
             "sigma_max": by1[g]["sigma_max"],
             "sigma_max_delta_t_b": by1[g]["sigma_max"] * (by2[g]["t_b"] - by1[g]["t_b"])}
            for g in common]
    expected = math.log(a1 / a2)
    bx.plot(common, [d["sigma_max_delta_t_b"] for d in diff], "o-", label="measured")
    bx.axhline(expected, color="k", ls=":", label=f"ln({a1:g}/{a2:g}) = {expected:.2f}")
    bx.set_ylim(0, 1.5 * expected)
    bx.set_xlabel(r"$\Gamma$")
    bx.set_ylabel(r"$\sigma_{max}\,[t_b(A_2) - t_b(A_1)]$")
    bx.set_title(f"{l2} against {l1}", fontsize=8)
    bx.legend(fontsize=7)
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=150)
    out = {"sweeps": dict(sweeps), "amplitudes": [a1, a2], "expected": expected,
           "differences": diff,
           "fits": {label: table["fits"]["t_b"] for label, table in tables.items()}}
    args.json.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=1))
    print(args.figure)


if __name__ == "__main__":
    main()
