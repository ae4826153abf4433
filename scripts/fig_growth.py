"""Growth rates from noise against linear theory (the paper's Fig. 2), from a Gamma sweep.

Presets (each Gamma one run of the growth scene from white noise, spectrum columns S_l, the
paper's dt = 0.0012 / Gamma^2 with the second-order extrapolated scheme, t_end = 0.06 / Gamma^2,
about five e-foldings of the dominant mode):

    ./mf python scripts/fig_growth.py --preset quick   # 800 vertices, l <= 10 (minutes)
    ./mf python scripts/fig_growth.py --preset full    # 12208 vertices, l <= 16 (hours)
    ./mf python scripts/fig_growth.py --preset full --gammas 2 --t-end-scale 0.05 --dt-scale 0.5
                                                       # the time-error check (docs/analysis.md)

Runs go to results/growth_<preset>/gamma_<G> (resumable, scripts/sweep.py); the figure to
``--figure`` (default results/figures/growth_rates_<preset>.png) and the table to ``--json``
(default results/benchmarks/growth_rates_<preset>.json; the tracked files need ``--figure
docs/figures/growth_rates_<preset>.png --json docs/benchmarks/growth_rates_<preset>.json``):
for every Gamma the simulated sigma_l (half the slope of log S_l over the automatic linear window)
of each unstable l with its error against sigma_l = l(l+1)/4 (8 pi Gamma - l(l+1)/2), and the
dominant mode. ``--collect`` skips the runs.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from membrane_fem import spectral

ROOT = Path(__file__).resolve().parents[1]
GAMMAS = "0.5,1,1.5,2,3"
# full: white noise only up to l = 24 (well above the fitted l <= 16): noise up to the mesh
# scale of 12208 vertices moves nodes by ~7e-3 R in its stiff relaxation whatever the step,
# more than the step limiter's move bound, which then cannot settle (measured at Gamma = 0.5)
PRESETS = {"quick": {"vertices": 800, "lmax": 10, "lagged": False, "noise_lmax": 0},
           "full": {"vertices": 12208, "lmax": 16, "lagged": True, "noise_lmax": 24}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", choices=sorted(PRESETS), default="quick")
    ap.add_argument("--gammas", default=GAMMAS)
    ap.add_argument("--ranks", type=int, default=1)
    ap.add_argument("--t-end-scale", type=float, default=0.06,
                    help="t_end = this / Gamma^2 (0.06: about five e-foldings of the dominant "
                         "mode; the full preset's Gamma = 2 and 3 used 0.05, see docs)")
    ap.add_argument("--dt-scale", type=float, default=1.0,
                    help="dt = this x the paper's 0.0012 / Gamma^2 (a time-error check; runs, "
                         "table and figure get a _dt<scale> suffix unless it is 1)")
    ap.add_argument("--collect", action="store_true", help="only collect existing runs")
    ap.add_argument("--figure", type=Path, default=None,
                    help="figure (default results/figures/growth_rates_<preset>[_dt<scale>].png)")
    ap.add_argument("--json", type=Path, default=None,
                    help="table (default "
                         "results/benchmarks/growth_rates_<preset>[_dt<scale>].json)")
    args = ap.parse_args()
    p = PRESETS[args.preset]
    name = args.preset + ("" if args.dt_scale == 1.0 else f"_dt{args.dt_scale:g}")
    figure = args.figure or ROOT / "results" / "figures" / f"growth_rates_{name}.png"
    table = args.json or ROOT / "results" / "benchmarks" / f"growth_rates_{name}.json"
    out = ROOT / "results" / f"growth_{name}"
    sweep = [sys.executable, str(ROOT / "scripts" / "sweep.py")]
    if not args.collect:
        sets = [f"mesh.vertices={p['vertices']}", f"analysis.spectrum_lmax={p['lmax']}",
                "time.scheme=extrapolated", "initial.amplitude=1e-4", "output.every=1000",
                f"solver.lagged_lu={str(p['lagged']).lower()}", f"initial.lmax={p['noise_lmax']}"]
        cmd = [*sweep, "run", "growth", "--gammas", args.gammas, "--out", str(out),
               "--ranks", str(args.ranks), "--t-end-scale", str(args.t_end_scale),
               "--dt-scale", f"{args.dt_scale:g}"]
        for s in sets:
            cmd += ["--set", s]
        if subprocess.run(cmd).returncode:
            print("some runs failed; collecting the others", file=sys.stderr)
    table.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run([*sweep, "collect", str(out), "--json", str(table)], check=True,
                   stdout=subprocess.DEVNULL)
    data = json.loads(table.read_text())
    summary = []
    for run in data["runs"]:
        rates = run.get("growth_rates", {})
        unstable = {int(l): r for l, r in rates.items() if r["theory"] > 0}
        if not unstable:
            continue
        dom = max(unstable, key=lambda l: unstable[l]["theory"])
        summary.append({"gamma": run["gamma"], "dominant_l": dom,
                        "dominant_rel_error": unstable[dom]["rel_error"],
                        "max_other_rel_error": max([abs(r["rel_error"]) for l, r in
                                                    unstable.items() if l != dom], default=None)})
    data["summary"] = summary
    table.write_text(json.dumps(data, indent=2) + "\n")
    print(json.dumps(summary, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 4.0))
    G = np.linspace(0.0, max([float(g) for g in args.gammas.split(",")]
                             + [run["gamma"] for run in data["runs"]]) * 1.1, 200)
    for l in range(2, p["lmax"] + 1):
        ax.plot(G, spectral.growth_rate_theory(l, G), color=plt.cm.viridis(l / p["lmax"]),
                lw=0.9, label=f"$\\ell={l}$" if l <= 8 else None)
    env = np.max([spectral.growth_rate_theory(l, G) for l in range(2, p["lmax"] + 1)], axis=0)
    ax.fill_between(G, 0.97 * env, env, color="0.8", label="dominant mode")
    for run in data["runs"]:
        for l, r in run.get("growth_rates", {}).items():
            if r["theory"] > 0:
                ax.plot(run["gamma"], r["sigma"], "o", ms=3.5,
                        color=plt.cm.viridis(int(l) / p["lmax"]), mec="k", mew=0.4)
    ax.set_ylim(bottom=0)
    ax.set_xlabel(r"$\Gamma$")
    ax.set_ylabel(r"$\sigma_\ell\, t_c$")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=130)
    print(f"wrote {figure} and {table}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
