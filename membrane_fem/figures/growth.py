"""Growth rates from noise against linear theory (the paper's Fig. 2), from a Gamma sweep.

Presets (each Gamma one run of the growth scene from white noise, spectrum columns S_l, the
paper's dt = 0.0012 / Gamma^2 with the second-order extrapolated scheme, t_end = 0.06 / Gamma^2,
about five e-foldings of the dominant mode): ``quick`` (800 vertices, l <= 10, minutes) and
``full`` (12208 vertices, l <= 16, hours). Runs go to results/growth_<preset>/gamma_<G>
(resumable, :mod:`membrane_fem.sweep`); the table has for every Gamma the simulated sigma_l
(half the slope of log S_l over the automatic linear window) of each unstable l with its error
against sigma_l = l(l+1)/4 (8 pi Gamma - l(l+1)/2), and the dominant mode.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from membrane_fem import spectral, sweep

ROOT = Path(__file__).resolve().parents[2]
GAMMAS = "0.5,1,1.5,2,3"
# full: white noise only up to l = 24 (well above the fitted l <= 16): noise up to the mesh
# scale of 12208 vertices moves nodes by ~7e-3 R in its stiff relaxation whatever the step,
# more than the step limiter's move bound, which then cannot settle (measured at Gamma = 0.5)
PRESETS = {"quick": {"vertices": 800, "lmax": 10, "lagged": False, "noise_lmax": 0},
           "full": {"vertices": 12208, "lmax": 16, "lagged": True, "noise_lmax": 24}}


def summary(data: dict) -> list[dict]:
    """Per Gamma: the dominant unstable l, its rate error and the largest of the others'."""
    out = []
    for run in data["runs"]:
        rates = run.get("growth_rates", {})
        unstable = {int(l): r for l, r in rates.items() if r["theory"] > 0}
        if not unstable:
            continue
        dom = max(unstable, key=lambda l: unstable[l]["theory"])
        out.append({"gamma": run["gamma"], "dominant_l": dom,
                    "dominant_rel_error": unstable[dom]["rel_error"],
                    "max_other_rel_error": max([abs(r["rel_error"]) for l, r in
                                                unstable.items() if l != dom], default=None)})
    return out


def figure(data: dict, gammas: str, lmax: int, path: Path) -> None:
    """The theory's sigma_l(Gamma) for every l, the dominant envelope, the measured rates."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 4.0))
    G = np.linspace(0.0, max([float(g) for g in gammas.split(",")]
                             + [run["gamma"] for run in data["runs"]]) * 1.1, 200)
    for l in range(2, lmax + 1):
        ax.plot(G, spectral.growth_rate_theory(l, G), color=plt.cm.viridis(l / lmax),
                lw=0.9, label=f"$\\ell={l}$" if l <= 8 else None)
    env = np.max([spectral.growth_rate_theory(l, G) for l in range(2, lmax + 1)], axis=0)
    ax.fill_between(G, 0.97 * env, env, color="0.8", label="dominant mode")
    for run in data["runs"]:
        for l, r in run.get("growth_rates", {}).items():
            if r["theory"] > 0:
                ax.plot(run["gamma"], r["sigma"], "o", ms=3.5,
                        color=plt.cm.viridis(int(l) / lmax), mec="k", mew=0.4)
    ax.set_ylim(bottom=0)
    ax.set_xlabel(r"$\Gamma$")
    ax.set_ylabel(r"$\sigma_\ell\, t_c$")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)


def main(preset: str, gammas: str, ranks: int, t_end_scale: float, dt_scale: float,
         collect_only: bool, figure_path: Path | None, json_path: Path | None) -> int:
    """``scripts/fig_growth.py``: the sweep (unless ``collect_only``), its table with the
    summary, and the figure; a ``_dt<scale>`` suffix on runs, table and figure unless
    ``dt_scale`` is 1."""
    p = PRESETS[preset]
    name = preset + ("" if dt_scale == 1.0 else f"_dt{dt_scale:g}")
    figure_path = figure_path or ROOT / "results" / "figures" / f"growth_rates_{name}.png"
    table = json_path or ROOT / "results" / "benchmarks" / f"growth_rates_{name}.json"
    out = ROOT / "results" / f"growth_{name}"
    if not collect_only:
        sets = [f"mesh.vertices={p['vertices']}", f"analysis.spectrum_lmax={p['lmax']}",
                "time.scheme=extrapolated", "initial.amplitude=1e-4", "output.every=1000",
                f"solver.linear={'lagged' if p['lagged'] else 'lu'}",
                f"initial.lmax={p['noise_lmax']}"]
        code = sweep.run("growth", [float(g) for g in gammas.split(",")], out, ranks=ranks,
                         t_end_scale=float(str(t_end_scale)), dt_scale=float(f"{dt_scale:g}"),
                         sets=sets)
        if code:
            print("some runs failed; collecting the others", file=sys.stderr)
    table.parent.mkdir(parents=True, exist_ok=True)
    table.write_text(json.dumps(sweep.collect(out), indent=2) + "\n")
    data = json.loads(table.read_text())
    data["summary"] = summary(data)
    table.write_text(json.dumps(data, indent=2) + "\n")
    print(json.dumps(data["summary"], indent=1))
    figure(data, gammas, p["lmax"], figure_path)
    print(f"wrote {figure_path} and {table}")
    return 0
