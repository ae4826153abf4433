"""Sweeps over Gamma: one run folder per value, resumable, usable as a cluster job array.

    ./mf python scripts/sweep.py run SCENE --gammas 0.5,1,1.5,2,3 --out DIR [--ranks N]
        [--index I] [--t-end-scale T] [--dt-scale S] [--set key=value ...]
    ./mf python scripts/sweep.py collect DIR [--json FILE] [--figure FILE.png]

``run`` starts (or resumes) ``DIR/gamma_<G>`` for each Gamma, or only the I-th with
``--index`` (e.g. ``--index $SLURM_ARRAY_TASK_ID``), each as ``mpiexec -n N membrane-fem run``
(one process with N = 1). A finished folder is skipped, a folder with a checkpoint is resumed.
The step is S times the paper's dt = 0.0012 / Gamma^2 (``--dt-scale S``, default 1) and, with
``--t-end-scale T``, the end time T / Gamma^2 (the buckling time scale), unless ``--set`` gives
them.

``collect`` reads every ``gamma_*`` folder: status, t_b, t_s and the smoothing duration, and
from the frames the neck radius, t_f (the neck at the mesh resolution) and the folding duration
t_f - t_s (membrane_fem.analysis); with spectrum columns (``analysis.spectrum_lmax``) also the
growth rate of every l from its power (half the slope of log S in the automatic linear
window) against theory. It fits power laws t ~ Gamma^k over the runs that reached each regime
and writes a JSON table and, with ``--figure``, the time-scale plot (the paper's Fig. 5).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from membrane_fem import analysis, spectral


def folder_for(out: Path, gamma: float) -> Path:
    return out / f"gamma_{gamma:g}"


def status_of(folder: Path) -> str:
    try:
        return json.loads((folder / "status.json").read_text())["status"]
    except (OSError, ValueError, KeyError):
        return "absent"


def command(scene: str, gamma: float, folder: Path, ranks: int, sets: list[str],
            t_end_scale: float | None, dt_scale: float = 1.0) -> list[str]:
    exe = Path(sys.executable).parent
    base = [str(exe / "membrane-fem")]
    if ranks > 1:
        mpiexec = exe / "mpiexec"
        base = [str(mpiexec if mpiexec.exists() else shutil.which("mpiexec")), "-n", str(ranks),
                *base]
    if (folder / "checkpoint.npz").exists() and status_of(folder) != "finished":
        return [*base, "run", "--resume", str(folder), "--no-progress"]
    given = {s.split("=", 1)[0] for s in sets}
    extra = [f"gamma={gamma:g}"]
    if "time.dt" not in given:
        extra.append(f"time.dt={dt_scale * 0.0012 / gamma**2:.6g}")
    if t_end_scale and "time.t_end" not in given:
        extra.append(f"time.t_end={t_end_scale / gamma**2:.6g}")
    args = [*base, "run", scene, "--out", str(folder), "--overwrite", "--no-progress"]
    for s in [*extra, *sets]:
        args += ["--set", s]
    return args


def run(args) -> int:
    gammas = [float(g) for g in args.gammas.split(",")]
    if args.index is not None:
        gammas = [gammas[args.index]]
    worst = 0
    for g in gammas:
        folder = folder_for(args.out, g)
        if status_of(folder) == "finished":
            print(f"Gamma = {g:g}: finished, skipped ({folder})", flush=True)
            continue
        cmd = command(args.scene, g, folder, args.ranks, args.set, args.t_end_scale,
                      args.dt_scale)
        print(f"Gamma = {g:g}: {' '.join(cmd)}", flush=True)
        worst = max(worst, subprocess.run(cmd).returncode)
    return worst


#: The t_s detector's threshold (fraction of the peak bending power) and running-median window
#: (rows): ``collect`` refits the smoothing duration for each pair (the default is 0.05, 9).
SMOOTHING_FRACTIONS = (0.03, 0.05, 0.1)
SMOOTHING_WINDOWS = (5, 9, 15)


def power_law(x: list[float], y: list[float]) -> dict | None:
    """Least-squares slope of log y against log x with its standard error."""
    if len(x) < 3:
        return None
    lx, ly = np.log(x), np.log(y)
    A = np.column_stack([lx, np.ones_like(lx)])
    coef, res, *_ = np.linalg.lstsq(A, ly, rcond=None)
    dof = len(x) - 2
    s2 = float(res[0]) / dof if dof > 0 and len(res) else 0.0
    cov = s2 * np.linalg.inv(A.T @ A)
    return {"exponent": float(coef[0]), "stderr": float(np.sqrt(cov[0, 0])),
            "prefactor": float(np.exp(coef[1])), "points": len(x)}


def collect(args) -> int:
    rows = []
    series = {}  # the time series of the runs with a contact, for the detector refits below
    for folder in sorted(args.out.glob("gamma_*"), key=lambda p: float(p.name[6:])):
        g = float(folder.name[6:])
        row = {"gamma": g, "folder": str(folder), "status": status_of(folder)}
        if not (folder / "timeseries.csv").exists():
            rows.append(row)
            continue
        ts = analysis.read_timeseries(folder)
        row.update(analysis.regimes(ts))
        if row["t_b"] is not None:
            series[g] = ts
        # e-foldings of the fastest linear mode before first contact (t_b ~ ln(A_c/A_0)/sigma)
        sigma_max = max(float(spectral.growth_rate_theory(l, g)) for l in range(2, 60))
        row["sigma_max"] = sigma_max
        row["sigma_max_t_b"] = (None if row["t_b"] is None or sigma_max <= 0
                                else sigma_max * row["t_b"])
        if (folder / "frames").is_dir():  # folding: until the neck reaches the mesh resolution
            necks = analysis.neck_series(folder)
            # the shape detector of the end of smoothing (the axisymmetric cup)
            row["t_cup"] = analysis.cup_time(necks, row["t_b"])
            row["cup_duration"] = None if row["t_cup"] is None else row["t_cup"] - row["t_b"]
            # folding comes after smoothing: t_cup, else the energy detector's t_s, else t_b
            after = next((row[k] for k in ("t_cup", "t_s_end", "t_b") if row.get(k)), None)
            row["t_f_end"] = analysis.folding_time(necks, after=after)
            row["t_f_after"] = after
            ok = np.isfinite(necks["r_neck"])
            row["r_neck_last"] = float(necks["r_neck"][ok][-1]) if ok.any() else None
            row["h_last"] = float(necks["h"][-1]) if len(necks["h"]) else None
            row["folding_duration"] = (None if row["t_f_end"] is None or row["t_s_end"] is None
                                       else row["t_f_end"] - row["t_s_end"])
            row["folding_duration_cup"] = (None if row["t_f_end"] is None or not row["t_cup"]
                                           else row["t_f_end"] - row["t_cup"])
            row["moment_spread_last"] = float(necks["spread"][-1]) if len(necks["t"]) else None
        spec = sorted(int(k[2:]) for k in ts if k.startswith("S_"))
        if spec:
            rates = {}
            for l in spec:
                sigma, i, j = spectral.growth_rate_from_power(ts["t"], ts[f"S_{l}"])
                theory = float(spectral.growth_rate_theory(l, g))
                rates[l] = {"sigma": sigma, "theory": theory, "window": [float(ts["t"][i]),
                                                                         float(ts["t"][j - 1])],
                            "rel_error": sigma / theory - 1.0 if theory > 0 else None}
            row["growth_rates"] = rates
        rows.append(row)
    fits = {}
    for key in ("t_b", "smoothing_duration", "cup_duration", "folding_duration"):
        pts = [(r["gamma"], r[key]) for r in rows if r.get(key)]
        fits[key] = power_law([p[0] for p in pts], [p[1] for p in pts])
    # the t_s detector's two choices (docs/analysis.md): the exponent of t_s - t_b for each
    sensitivity = []
    for fraction in SMOOTHING_FRACTIONS:
        for window in SMOOTHING_WINDOWS:
            pts = []
            for g, ts in series.items():
                reg = analysis.regimes(ts, fraction=fraction, window=window)
                if reg["smoothing_duration"]:
                    pts.append((g, reg["smoothing_duration"]))
            fit = power_law([p[0] for p in pts], [p[1] for p in pts])
            sensitivity.append({"fraction": fraction, "window": window, "fit": fit,
                                "durations": dict(pts)})
    fits["smoothing_duration_sensitivity"] = sensitivity
    out = {"runs": rows, "fits": fits}
    text = json.dumps(out, indent=2)
    if args.json:
        args.json.write_text(text + "\n")
    print(text)
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(4.5, 3.6))
        for key, marker, label in (("t_b", "o", "$t_b$"), ("smoothing_duration", "s", "$t_s$"),
                                   ("cup_duration", "D", "$t_s$ (cup)"),
                                   ("folding_duration", "^", "$t_f$")):
            if key not in args.keys.split(","):
                continue
            pts = [(r["gamma"], r[key]) for r in rows if r.get(key)]
            if not pts:
                continue
            x, y = np.array(pts).T
            ax.loglog(x, y, marker, label=label)
            f = fits[key]
            if f:
                xx = np.geomspace(x.min(), x.max(), 20)
                ax.loglog(xx, f["prefactor"] * xx ** f["exponent"], "--",
                          label=f"fit $\\Gamma^{{{f['exponent']:.2f}}}$")
        ax.set_xlabel(r"$\Gamma$")
        ax.set_ylabel(r"$t / t_c$")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.figure, dpi=130)
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    r = sub.add_parser("run")
    r.add_argument("scene")
    r.add_argument("--gammas", required=True)
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--ranks", type=int, default=1)
    r.add_argument("--index", type=int, default=None)
    r.add_argument("--t-end-scale", type=float, default=None)
    r.add_argument("--dt-scale", type=float, default=1.0,
                   help="time.dt = this x the paper's 0.0012 / Gamma^2 (unless --set time.dt)")
    r.add_argument("--set", action="append", default=[])
    c = sub.add_parser("collect")
    c.add_argument("out", type=Path)
    c.add_argument("--json", type=Path, default=None)
    c.add_argument("--figure", type=Path, default=None)
    c.add_argument("--keys", default="t_b,smoothing_duration,cup_duration,folding_duration",
                   help="time scales to draw (e.g. only t_b for runs that end after buckling)")
    args = ap.parse_args()
    return run(args) if args.what == "run" else collect(args)


if __name__ == "__main__":
    sys.exit(main())
