"""The power budget of a run in three panels (buckling, smoothing, folding), as the paper's Fig. 3.

Plotted: the viscous dissipation D, dE_b/dt, the pressure power -dE_p/dt, the contact power
-dE_c/dt and the residual D + dE_b + dE_p + dE_c - area_power (units kappa_b / t_c). The balance
reads D + dE_b = -dE_p - dE_c. Regime boundaries t_b, t_s from membrane_fem.analysis
(docs/analysis.md); a regime the run has not reached is left out. The buckling panel starts at
the least D before t_b (after the fast relaxation of the initial noise's high degrees).

Usage: ./mf python scripts/fig_power.py RUN [--out FILE.png] [--json FILE.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from membrane_fem import analysis


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ts = analysis.read_timeseries(args.run)
    reg = analysis.regimes(ts)
    t = ts["t"]
    # the buckling panel starts where D is least before t_b: the relaxation of the initial
    # noise's high degrees (a fast transient with D ~ 1e5) is over there
    t0 = 0.0
    if reg["t_b"] is not None:
        pre = np.flatnonzero(t < reg["t_b"])
        if len(pre):
            t0 = float(t[pre[np.argmin(ts["D"][pre])]])
    summary_t0 = t0
    edges = [t0] + [x for x in (reg["t_b"], reg["t_s_end"]) if x is not None] + [t[-1]]
    names = ["buckling", "smoothing", "folding"][: len(edges) - 1]
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.6), squeeze=False)
    curves = [("D", ts["D"], "C0"), (r"$\dot E_b$", ts["dE_b"], "C1"),
              (r"$-\dot E_p$", -ts["dE_p"], "C2"), (r"$-\dot E_c$", -ts.get("dE_c", 0 * t), "C3"),
              ("residual", ts["residual"], "C4")]
    summary = {"run": str(args.run), **reg, "t_start_buckling_panel": summary_t0, "panels": {}}
    for ax, name, a, b in zip(axes[0], names, edges[:-1], edges[1:], strict=False):
        sel = (t >= a) & (t <= b)
        for label, y, color in curves:
            ax.plot(t[sel], y[sel], color=color, lw=1.2, label=label)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_title(name)
        ax.set_xlabel(r"$t / t_c$")
        dmax = float(np.abs(ts["D"][sel]).max())
        summary["panels"][name] = {
            "t": [float(a), float(b)], "max_D": dmax,
            "max_abs_residual_over_max_D": float(np.abs(ts["residual"][sel]).max() / dmax),
            "median_abs_residual_over_D": float(np.median(np.abs(ts["residual"][sel])
                                                          / np.abs(ts["D"][sel])))}
    axes[0][0].set_ylabel(r"power / ($\kappa_b / t_c$)")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    out = args.out or args.run / "power_budget.png"
    fig.savefig(out, dpi=130)
    print(out)
    summary["closure_max_abs_residual_over_max_D"] = analysis.budget_closure(ts)
    after = t >= summary_t0
    summary["closure_after_initial_transient"] = float(np.abs(ts["residual"][after]).max()
                                                      / np.abs(ts["D"][after]).max())
    text = json.dumps(summary, indent=2)
    if args.json:
        args.json.write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
