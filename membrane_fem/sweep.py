"""Sweeps over Gamma: one run folder per value, resumable, usable as a cluster job array.

:func:`run` starts (or resumes) ``DIR/gamma_<G>`` for each Gamma, or only the I-th with
``index`` (e.g. ``--index $SLURM_ARRAY_TASK_ID``), each as ``mpiexec -n N membrane-fem run``
(one process with N = 1). A finished folder is skipped, a folder with a checkpoint is resumed.
The step is S times the paper's dt = 0.0012 / Gamma^2 (``dt_scale``, default 1) and, with
``t_end_scale`` T, the end time T / Gamma^2 (the buckling time scale), unless the scene keys
given set them.

:func:`collect` reads every ``gamma_*`` folder: status, t_b, t_s and the smoothing duration, and
from the frames the neck radius, t_f (the neck at the mesh resolution) and the folding duration
t_f - t_s (:mod:`membrane_fem.analysis`); with spectrum columns (``analysis.spectrum_lmax``)
also the growth rate of every l from its power (half the slope of log S in the automatic linear
window) against theory. It fits power laws t ~ Gamma^k over the runs that reached each regime;
:func:`figure` draws the time-scale plot (the paper's Fig. 5).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from membrane_fem import analysis, spectral
from membrane_fem.analysis.fits import power_law
from membrane_fem.analysis.series import status_of

#: The t_s detector's threshold (fraction of the peak bending power) and running-median window
#: (rows): :func:`collect` refits the smoothing duration for each pair (the default is 0.05, 9).
SMOOTHING_FRACTIONS = (0.03, 0.05, 0.1)
SMOOTHING_WINDOWS = (5, 9, 15)
#: The time scales of a table, with their markers and labels in :func:`figure`.
KEYS = (("t_b", "o", "$t_b$"), ("smoothing_duration", "s", "$t_s$"),
        ("cup_duration", "D", "$t_s$ (cup)"), ("folding_duration", "^", "$t_f$"))


def folder_for(out: Path, gamma: float) -> Path:
    """The run folder of one Gamma."""
    return out / f"gamma_{gamma:g}"


def command(scene: str, gamma: float, folder: Path, ranks: int, sets: list[str],
            t_end_scale: float | None, dt_scale: float = 1.0) -> list[str]:
    """The command that starts (or resumes) the run of one Gamma."""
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


def run(scene: str, gammas: list[float], out: Path, *, ranks: int = 1, index: int | None = None,
        t_end_scale: float | None = None, dt_scale: float = 1.0,
        sets: list[str] | None = None) -> int:
    """Every Gamma's run (only the ``index``-th with ``index``); returns the worst exit code."""
    if index is not None:
        gammas = [gammas[index]]
    worst = 0
    for g in gammas:
        folder = folder_for(out, g)
        if status_of(folder) == "finished":
            print(f"Gamma = {g:g}: finished, skipped ({folder})", flush=True)
            continue
        cmd = command(scene, g, folder, ranks, sets or [], t_end_scale, dt_scale)
        print(f"Gamma = {g:g}: {' '.join(cmd)}", flush=True)
        worst = max(worst, subprocess.run(cmd).returncode)
    return worst


def folding_row(folder: Path, row: dict) -> None:
    """The shape detector of the end of smoothing (the axisymmetric cup) and folding, until
    the neck reaches the mesh resolution, from the frames of ``folder`` (into ``row``)."""
    necks = analysis.neck_series(folder)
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


def growth_rates(ts: dict[str, np.ndarray], gamma: float) -> dict[int, dict] | None:
    """Every spectrum column's rate against theory (None: the run has no spectrum)."""
    spec = sorted(int(k[2:]) for k in ts if k.startswith("S_"))
    if not spec:
        return None
    rates = {}
    for l in spec:
        sigma, i, j = spectral.growth_rate_from_power(ts["t"], ts[f"S_{l}"])
        theory = float(spectral.growth_rate_theory(l, gamma))
        rates[l] = {"sigma": sigma, "theory": theory, "window": [float(ts["t"][i]),
                                                                 float(ts["t"][j - 1])],
                    "rel_error": sigma / theory - 1.0 if theory > 0 else None}
    return rates


def collect_row(folder: Path) -> tuple[dict, dict[str, np.ndarray] | None]:
    """One Gamma's row, and its time series if it has a contact (else None)."""
    g = float(folder.name[6:])
    row = {"gamma": g, "folder": str(folder), "status": status_of(folder)}
    if not (folder / "timeseries.csv").exists():
        return row, None
    ts = analysis.read_timeseries(folder)
    row.update(analysis.regimes(ts))
    # e-foldings of the fastest linear mode before first contact (t_b ~ ln(A_c/A_0)/sigma)
    sigma_max = spectral.fastest_rate(g)[0]
    row["sigma_max"] = sigma_max
    row["sigma_max_t_b"] = (None if row["t_b"] is None or sigma_max <= 0
                            else sigma_max * row["t_b"])
    if (folder / "frames").is_dir():
        folding_row(folder, row)
    rates = growth_rates(ts, g)
    if rates is not None:
        row["growth_rates"] = rates
    return row, (ts if row["t_b"] is not None else None)


def sensitivity(series: dict[float, dict[str, np.ndarray]]) -> list[dict]:
    """The t_s detector's two choices (docs/analysis.md): the exponent of t_s - t_b for each
    threshold and window."""
    out = []
    for fraction in SMOOTHING_FRACTIONS:
        for window in SMOOTHING_WINDOWS:
            pts = []
            for g, ts in series.items():
                reg = analysis.regimes(ts, fraction=fraction, window=window)
                if reg["smoothing_duration"]:
                    pts.append((g, reg["smoothing_duration"]))
            fit = power_law([p[0] for p in pts], [p[1] for p in pts])
            out.append({"fraction": fraction, "window": window, "fit": fit,
                        "durations": dict(pts)})
    return out


def collect(out: Path) -> dict:
    """The table of every ``gamma_*`` folder of ``out``: ``runs`` and ``fits``."""
    rows = []
    series = {}  # the time series of the runs with a contact, for the detector refits
    for folder in sorted(out.glob("gamma_*"), key=lambda p: float(p.name[6:])):
        row, ts = collect_row(folder)
        rows.append(row)
        if ts is not None:
            series[row["gamma"]] = ts
    fits = {}
    for key, _, _ in KEYS:
        pts = [(r["gamma"], r[key]) for r in rows if r.get(key)]
        fits[key] = power_law([p[0] for p in pts], [p[1] for p in pts])
    fits["smoothing_duration_sensitivity"] = sensitivity(series)
    return {"runs": rows, "fits": fits}


def figure(table: dict, keys: list[str], path: Path) -> None:
    """The time scales ``keys`` of a :func:`collect` table against Gamma, with their fits."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 3.6))
    for key, marker, label in KEYS:
        if key not in keys:
            continue
        pts = [(r["gamma"], r[key]) for r in table["runs"] if r.get(key)]
        if not pts:
            continue
        x, y = np.array(pts).T
        ax.loglog(x, y, marker, label=label)
        f = table["fits"][key]
        if f:
            xx = np.geomspace(x.min(), x.max(), 20)
            ax.loglog(xx, f["prefactor"] * xx ** f["exponent"], "--",
                      label=f"fit $\\Gamma^{{{f['exponent']:.2f}}}$")
    ax.set_xlabel(r"$\Gamma$")
    ax.set_ylabel(r"$t / t_c$")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def collect_main(out: Path, json_path: Path | None, figure_path: Path | None,
                 keys: list[str]) -> int:
    """``scripts/sweep.py collect``: the table printed, and written to ``json_path`` and drawn
    to ``figure_path`` where given."""
    table = collect(out)
    text = json.dumps(table, indent=2)
    if json_path:
        json_path.write_text(text + "\n")
    print(text)
    if figure_path:
        figure(table, keys, figure_path)
    return 0
