"""Snapshot rows of the collapse for several Gamma (the paper's Fig. 1), and the shape at the end.

Quick preset (800 vertices, error-controlled steps, end time 0.1 / Gamma^2; about half an hour
on one core for the three runs); full preset: the paper's protocol (3230 vertices, r_c = 0.15,
the paper's fixed dt = 0.0012 / Gamma^2 under the move limit). The error control is not used
on the full mesh: from the noise it resolves the relaxation of the mesh-scale modes and the
fast collapse, and at Gamma = 3 it held dt at 0.9-1.7e-5 (an eighth of the paper's) to
t = 6e-4, i.e. ~900 steps for the run against the fixed-step run's 218 (docs/analysis.md).

Runs go to results/snapshots_<preset>/gamma_<G> (:mod:`membrane_fem.sweep`: resumable); the
figure has in each row the frames nearest to the given times (fractions of the run's end time
or of its t_b; whole shape and the cut half), and the JSON for each Gamma t_b, the end time,
E_b at the end, and for the end frame and the frame at t_b / 2 the spectral character (the
power fractions of l = 2..10, the dominant l and the participation number, from the
least-squares spherical-harmonic fit of the nodes) and the axial symmetry (the spread of the
two principal moments perpendicular to the symmetry axis).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from membrane_fem import analysis, pictures, spectral, sweep

ROOT = Path(__file__).resolve().parents[2]
GAMMAS = "0.2,2.1,3"
#: Full preset: time.dt_min is absolute, since the default (time.dt / 1000) is 3e-5 at Gamma = 0.2,
#: and there the relaxation of the initial noise on 3230 vertices (speed 415 in the first solve)
#: needs the move limit's 2.9e-5 for its first step (measured). 1e-7 is below the default
#: at every Gamma of the figure (1.3e-7 at Gamma = 3); the Gamma = 3 and 2.1 runs, made with
#: their defaults, never came within 50x of it.
PRESETS = {"quick": {"vertices": 800, "cutoff": 0.0, "tolerance": 0.1, "extra": []},
           "full": {"vertices": 3230, "cutoff": 0.15, "tolerance": 0.0,
                    "extra": ["time.dt_min=1e-7"]}}
#: Default frames: the quick figure's, and for the full one the buckling pattern before contact
#: (half of t_b) and the first contact, then half of the run and its end.
TIMES = {"quick": "0.15,0.3,0.5,1.0", "full": "0.5tb,1tb,0.5,1.0"}


def half_tb(frames: list[dict], times: np.ndarray, t_b: float) -> dict:
    """:func:`shape_character` of the frame nearest t_b / 2 (the buckling pattern)."""
    k = int(np.argmin(np.abs(times - 0.5 * t_b)))
    return {"t": float(times[k]), **shape_character(frames[k]["x"])}


def frame_times(spec: str, t_end: float, t_b: float | None) -> list[float]:
    """The times of ``spec`` (``--times``) for one run, sorted (entries ``<f>tb`` need a t_b)."""
    out = []
    for item in spec.split(","):
        item = item.strip()
        if item.endswith("tb"):
            if t_b is None:
                raise SystemExit(f"--times {item}: the run has no first contact (t_b)")
            out.append(float(item[:-2]) * t_b)
        else:
            out.append(float(item) * t_end)
    return sorted(out)


def shape_character(x: np.ndarray, lmax: int = 10) -> dict:
    """Spectral and symmetry measures of a shape from its nodes: the dominant degree, the
    l = 2 fraction of the shape power (sum over m of r_lm^2, l >= 2), the fractions of all
    degrees 2..lmax and their participation number (sum p)^2 / sum p^2 (1: one degree; the
    number of degrees that share the power evenly), and the relative spread of the two
    principal moments perpendicular to the symmetry axis (0: axisymmetric)."""
    c = x.mean(axis=0)
    coeff = spectral.fit_coefficients(x, c, lmax)
    S = spectral.power_spectrum(coeff, lmax)
    power = np.array([S[l] * (2 * l + 1) for l in range(2, lmax + 1)])
    w = np.linalg.eigvalsh((x - c).T @ (x - c) / len(x))
    return {"dominant_l": int(2 + np.argmax(power)),
            "l2_power_fraction": float(power[0] / power.sum()),
            "power_fractions_l2_up": (power / power.sum()).round(4).tolist(),
            "participation_l": float(power.sum() ** 2 / (power**2).sum()),
            "perpendicular_moment_spread": analysis.moment_spread(x),
            "principal_moments": w.tolist()}


def run_sweep(preset: str, gammas: str, out: Path) -> None:
    """The preset's collapse runs (finished ones are skipped)."""
    p = PRESETS[preset]
    sets = [f"mesh.vertices={p['vertices']}", f"contact.cutoff={p['cutoff']}",
            "contact.implicit=true", "solver.linear=lagged",
            "time.scheme=extrapolated", f"time.tolerance={p['tolerance']}",
            "output.every=5", *p["extra"]]
    if sweep.run("collapse_reference", [float(g) for g in gammas.split(",")], out, t_end_scale=0.1,
                 sets=sets):
        print("some runs failed; drawing the others", file=sys.stderr)


def row(axes, g: float, folder: Path, spec: str) -> dict:
    """One Gamma's row of snapshots on ``axes``, and its entry of the table."""
    from PIL import Image

    files = pictures.frame_files(folder)
    frames = [pictures.load_frame(f) for f in files]
    times = np.array([f["t"] for f in frames])
    ts = analysis.read_timeseries(folder)
    t_b = analysis.buckling_time(ts)
    for j, t_show in enumerate(frame_times(spec, float(times[-1]), t_b)):
        k = int(np.argmin(np.abs(times - t_show)))
        png = folder / "pictures" / f"fig1_{k:04d}.png"
        png.parent.mkdir(exist_ok=True)
        pictures.snapshot(frames[k], png, label=f"t = {frames[k]['t']:.3g}")
        ax = axes[j]
        ax.imshow(Image.open(png))
        ax.set_axis_off()
        if j == 0:
            tb = "" if t_b is None else f", $t_b$ = {t_b:.3g}"
            ax.set_title(f"$\\Gamma = {g:g}${tb}", loc="left", fontsize=9)
    return {"gamma": g, "folder": str(folder), "t_b": t_b,
            "t_end": float(ts["t"][-1]), "E_b_end": float(ts["E_b"][-1]),
            "end_shape": shape_character(frames[-1]["x"]),
            "half_tb_shape": None if t_b is None else half_tb(frames, times, t_b)}


def main(preset: str, gammas: str, times: str | None, collect_only: bool,
         figure_path: Path | None, json_path: Path | None) -> int:
    """``scripts/fig_snapshots.py``: the runs (unless ``collect_only``), the figure and the
    table (defaults under results/, named after the preset)."""
    out = ROOT / "results" / f"snapshots_{preset}"
    if not collect_only:
        run_sweep(preset, gammas, out)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values = [float(g) for g in gammas.split(",")]
    spec = times or TIMES[preset]
    ncol = len(spec.split(","))
    fig, axes = plt.subplots(len(values), ncol,
                             figsize=(2.6 * ncol, 1.5 * len(values)), squeeze=False)
    table = [row(axes[i], g, out / f"gamma_{g:g}", spec) for i, g in enumerate(values)]
    fig.tight_layout()
    figure = figure_path or ROOT / "results" / "figures" / f"snapshots_{preset}.png"
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=150)
    js = json_path or ROOT / "results" / "benchmarks" / f"snapshots_{preset}.json"
    js.parent.mkdir(parents=True, exist_ok=True)
    js.write_text(json.dumps(table, indent=2) + "\n")
    print(json.dumps(table, indent=1))
    return 0
