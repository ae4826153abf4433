"""The power budget of a run in one panel per regime (buckling, smoothing, folding), as the paper's
Fig. 3.

Plotted: the viscous dissipation D, dE_b/dt, the pressure power -dE_p/dt, the contact power
-dE_c/dt and the residual D + dE_b + dE_p + dE_c - area_power (units kappa_b / t_c). The balance
reads D + dE_b = -dE_p - dE_c. The regimes are those of membrane_fem.plot.regime_spans
(docs/analysis.md): only a run with Gamma > 0 (``gamma`` of the folder's scene.toml) and a first
contact t_b has them; the buckling panel runs from the end of the initial transient to t_b,
smoothing from t_b to t_s (or the end of the run), folding from t_s, and a regime the run has
not reached is left out. A run without regimes (Gamma = 0, no contact) gets one panel, "whole
run".

The initial transient (membrane_fem.plot.transient_end) is the fast relaxation of the initial
noise's high degrees (D ~ 1e5 at t = 0): the rows before the row of least D before t_b (over the
whole run without contact), and always row 0, the initial shape's powers. The JSON's
``closure_after_initial_transient`` is max |residual| / max D over the rows after it (null if D
falls to the last row, e.g. a Gamma = 0 relaxation: all transient);
``closure_max_abs_residual_over_max_D`` is the same over every row.

With ``budget.csv`` (``output.instant_budget``: the instantaneous Onsager problem solved at
every frame, membrane_fem/budget.py) the panels show that problem's powers at the frames, the
paper's identity, whose residual is the solver's round-off (the JSON's
``instant_max_abs_residual_over_D`` per panel), and the row residual as a thin line. Each panel
also gets the integral form over its rows (:func:`membrane_fem.analysis.budget_integral`): the
free energy's change against the integrated dissipation, ``integral_unaccounted_fraction``, the
time error of the trajectory over the interval.

For the overview of any run (energies, powers, residual, dt) see ``membrane-fem plot RUN``.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from membrane_fem import analysis
from membrane_fem import plot as mplot


def main(run: Path, out: Path | None, json_path: Path | None) -> None:
    """``scripts/fig_power.py``: the figure (default RUN/power_budget.png), the summary printed
    and, with ``json_path``, written."""
    from matplotlib.figure import Figure

    ts = mplot.read_run(run)
    gamma = mplot.read_gamma(run)
    reg = analysis.regimes(ts)
    t = ts["t"]
    spans = mplot.regime_spans(ts, gamma=gamma)
    titles = {name: name for name, _, _ in spans}
    if not spans:
        why = ("Gamma unknown (no scene.toml)" if gamma is None else
               r"$\Gamma$ = 0" if not gamma > 0 else "no contact")
        spans = [("whole run", float(t[0]), float(t[-1]))]
        titles["whole run"] = f"whole run ({why}: no regimes)"
    i0 = mplot.transient_end(ts, t_b=reg["t_b"])
    fig = Figure(figsize=(4.2 * len(spans), 3.6))
    axes = fig.subplots(1, len(spans), squeeze=False)[0]
    inst = _instant(run)
    src, tt = (inst, inst["t"]) if inst is not None else (ts, t)
    curves = [("D", src["D"], "C0"), (r"$\dot E_b$", src["dE_b"], "C1"),
              (r"$-\dot E_p$", -src["dE_p"], "C2"),
              (r"$-\dot E_c$", -src.get("dE_c", np.zeros_like(tt)), "C3"),
              ("residual", src["residual"], "C4")]
    buckling = [a for name, a, _ in spans if name == "buckling"]
    summary = {"run": str(run), "gamma": gamma, **reg,
               "t_start_buckling_panel": buckling[0] if buckling else None,
               "initial_transient_end": None if i0 is None else float(t[i0]), "panels": {}}
    for ax, (name, a, b) in zip(axes, spans, strict=True):
        sel = (t >= a) & (t <= b)
        isel = (tt >= a) & (tt <= b)
        for label, y, color in curves:  # the frames of budget.csv marked
            ax.plot(tt[isel], y[isel], color=color, lw=1.2, label=label,
                    marker="o" if inst is not None else None, ms=2.5)
        if inst is not None:
            ax.plot(t[sel], ts["residual"][sel], color="C4", lw=0.5, alpha=0.6,
                    label="row residual")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_title(titles[name], fontsize=10)
        ax.set_xlabel(r"$t / t_c$")
        dmax = float(np.abs(ts["D"][sel]).max())
        panel = {
            "t": [float(a), float(b)], "max_D": dmax,
            "max_abs_residual_over_max_D": float(np.abs(ts["residual"][sel]).max() / dmax),
            "median_abs_residual_over_D": float(np.median(np.abs(ts["residual"][sel])
                                                          / np.abs(ts["D"][sel])))}
        if inst is not None and isel.any():
            panel["instant_frames"] = int(isel.sum())
            panel["instant_max_abs_residual_over_D"] = float(
                np.abs(inst["residual"][isel] / inst["D"][isel]).max())
        if sel.sum() >= 2:
            integral = analysis.budget_integral(ts, float(a), float(b))
            panel["integral_unaccounted_fraction"] = integral["unaccounted_fraction"]
            panel["integral_int_D"] = integral["int_D"]
        summary["panels"][name] = panel
    axes[0].set_ylabel(r"power / ($\kappa_b / t_c$)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    out = out or run / "power_budget.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    print(out)
    summary["closure_max_abs_residual_over_max_D"] = analysis.budget_closure(ts)
    summary["closure_after_initial_transient"] = mplot.closure_after_transient(ts)
    text = json.dumps(summary, indent=2)
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(text + "\n")
    print(text)


def _instant(run: Path) -> dict[str, np.ndarray] | None:
    """``budget.csv`` of the run as columns (None if the run did not write it)."""
    path = Path(run) / "budget.csv"
    if not path.exists():
        return None
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
