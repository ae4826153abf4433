"""Folding to the mesh resolution: neck radius against time for runs that fold, with t_f.

For each run folder: the neck radius of every frame (:func:`membrane_fem.analysis.neck_series`;
``method``, default the surface method), the mesh resolution h (mean corner edge), the
remeshes (``meta.json``) and the neck in the frames on either side of each, t_cup (the first
axisymmetric frame after contact) and t_f (``folding_time`` after t_cup: the neck at most h
after three narrowing frames; also at most 1.15 h, its sensitivity to the threshold), and
three folding durations: t_f - t_cup, t_f - t_s
(the energy detector) and the neck's closing time t_f - t_0.3, t_0.3 being the last frame
before t_f with a neck wider than 0.3 R (or none: the start of the final narrowing). Writes a
figure and a JSON summary with the power-law fits of each against Gamma, over all runs and over
the runs whose last frame is the paper's single-necked shape (``analysis.rim_loops`` = 1).
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np

from membrane_fem import analysis
from membrane_fem.analysis.fits import power_law
from membrane_fem.analysis.neck import closing_start, neck_radii

#: A looser end of folding, the neck at most this many h (the sensitivity of t_f to its
#: threshold; a run whose contact gives way at the neck's last frames reaches only this).
LOOSE = 1.15
#: The times and durations fitted against Gamma.
FIT_KEYS = ("t_f", f"t_f_{LOOSE:g}h", "folding_duration_cup", "folding_duration_ts",
            "neck_closing")


def neck_at_remeshes(necks: dict, meta: dict) -> list[dict]:
    """The neck across each remesh: the last frame before it and the first after, and the
    after-frame against the trend of the two frames before."""
    jumps = []
    for m in meta.get("remeshes", []):
        k = int(np.searchsorted(necks["t"], m["t"], side="right"))
        if 1 < k < len(necks["t"]):
            t3, r3 = necks["t"][k - 2:k + 1], necks["r_neck"][k - 2:k + 1]
            trend = r3[1] + (r3[1] - r3[0]) / (t3[1] - t3[0]) * (t3[2] - t3[1])
            jumps.append({"t": m["t"], "t_before": float(t3[1]), "t_after": float(t3[2]),
                          "before": float(r3[1]), "after": float(r3[2]),
                          "excess": float(r3[2] - trend)})
    return jumps


def summarise(folder: Path, method: str = "surface") -> dict:
    """One run's times, durations, last-frame shape, remeshes, resumes and neck series."""
    scene = tomllib.loads((folder / "scene.toml").read_text())
    # time.hold_contact as the run's scene.toml has it (absent from a scene.toml: made without
    # the hold; a resume of such a run takes the default, on)
    hold = scene.get("time", {}).get("hold_contact")
    ts = analysis.read_timeseries(folder)
    reg = analysis.regimes(ts)
    necks = analysis.neck_series(folder, method=method)
    t_cup = analysis.cup_time(necks, reg["t_b"])
    after = next((v for v in (t_cup, reg["t_s_end"], reg["t_b"]) if v), None)
    t_f = analysis.folding_time(necks, after=after)
    t_03 = closing_start(necks, t_f)
    meta = json.loads((folder / "meta.json").read_text())
    with np.load(analysis.frame_files(folder)[-1]) as d:
        loops = analysis.rim_loops(d["x"], d["cells"])  # 1: the paper's single-necked shape
    status = json.loads((folder / "status.json").read_text())
    ok = np.isfinite(necks["r_neck"])
    return {
        "folder": str(folder), "gamma": float(scene["gamma"]),
        "seed": scene.get("initial", {}).get("seed"), "hold_contact": hold,
        "vertices": scene.get("mesh", {}).get("vertices"),
        "t_b": reg["t_b"], "t_s_end": reg["t_s_end"],
        "t_cup": t_cup, "t_f": t_f,
        f"t_f_{LOOSE:g}h": analysis.folding_time(necks, after=after, resolution=LOOSE),
        "folding_duration_cup": None if t_f is None or t_cup is None
        else t_f - t_cup, "folding_duration_ts": None if t_f is None or not reg["t_s_end"]
        else t_f - reg["t_s_end"], "t_neck_0.3": t_03,
        "neck_closing": None if t_f is None else t_f - t_03,
        "t_last": float(ts["t"][-1]), "rim_loops_last": loops, "single_neck": loops == 1,
        "status": status.get("status"),
        "stopped_at_neck": status.get("stopped_at_neck"),
        "r_neck_last": float(necks["r_neck"][ok][-1]) if ok.any() else None,
        "h_last": float(necks["h"][-1]),
        "neck_method": method, "neck_at_remeshes": neck_at_remeshes(necks, meta),
        "remeshes": [{k: r[k] for k in ("step", "t", "vertices_before", "vertices_after",
                                        "quality_before", "quality_after")}
                     for r in meta.get("remeshes", [])],
        "resumed": [{k: r.get(k) for k in ("step", "t", "command")}
                    for r in meta.get("resumed", [])],
        "neck": {"t": necks["t"].tolist(), "r_neck": [None if not np.isfinite(v) else float(v)
                                                     for v in necks["r_neck"]],
                 "h": necks["h"].tolist(), "spread": necks["spread"].tolist()},
    }


def last_frame_cut(cut, folder: Path, r: dict, method: str, color, title: str) -> None:
    """The run's last frame on the axes ``cut``: its nodes within h/2 of a plane through the
    rim's axis (the symmetry axis without a rim)."""
    with np.load(analysis.frame_files(folder)[-1]) as d:
        x, cells, t_last = d["x"], d["cells"], float(d["t"])
    found = (analysis.surface_rim(x, cells) if method == "surface"
             else analysis.rim(x, cells))
    c, a = (found[0], found[1]) if found else analysis.symmetry_axis(x)
    e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    p = x - c
    near = np.abs(p @ e2) < 0.5 * r["h_last"]
    cut.plot(p[near] @ e1, p[near] @ a, ".", ms=2, color=color)
    cut.set_aspect("equal")
    cut.set_title(f"{title}, t = {t_last:.3f}"
                  + ("" if r["single_neck"] else f" ({r['rim_loops_last']} rim loops)"),
                  fontsize=8)
    cut.tick_params(labelsize=7)


def figure(runs: list[dict], folders: list[Path], method: str, columns: int,
           path: Path) -> None:
    """Every run's neck radius, h, t_cup, remeshes and t_f; below, each last frame cut."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seeds, holds = {r["seed"] for r in runs}, {bool(r["hold_contact"]) for r in runs}

    def label(r: dict) -> str:
        return (f"$\\Gamma$ = {r['gamma']:g}" + (f", seed {r['seed']}" if len(seeds) > 1 else "")
                + (", held" if len(holds) > 1 and r["hold_contact"] else ""))

    # matplotlib's ten cycle colours, or twenty for more runs
    palette = [f"C{k}" for k in range(10)] if len(runs) <= 10 else list(plt.cm.tab20.colors)
    ncol = columns or len(runs)
    nrow = math.ceil(len(runs) / ncol)
    fig = plt.figure(figsize=(max(7.0, 2.6 * ncol), 4.2 + 3.2 * nrow))
    grid = fig.add_gridspec(1 + nrow, ncol, height_ratios=[1.3] + [1.0] * nrow)
    ax = fig.add_subplot(grid[0, :])
    for k, (r, folder) in enumerate(zip(runs, folders, strict=True)):
        last_frame_cut(fig.add_subplot(grid[1 + k // ncol, k % ncol]), folder, r, method,
                       palette[k % len(palette)], label(r))
    for k, r in enumerate(runs):
        c = palette[k % len(palette)]
        t = np.array(r["neck"]["t"])
        rn = neck_radii(r["neck"])
        ax.plot(t, rn, ".-", color=c, ms=3, lw=0.8, label=label(r))
        ax.plot(t, r["neck"]["h"], ":", color=c, lw=0.8)
        for m in r["remeshes"]:
            ax.axvline(m["t"], color=c, lw=0.5, alpha=0.5)
        if r["t_cup"]:
            ax.axvline(r["t_cup"], color=c, ls="--", lw=0.8)
        if r["t_f"]:
            ax.plot([r["t_f"]], [rn[np.argmin(np.abs(t - r["t_f"]))]], "*", color=c, ms=12)
    ax.set_xlabel("t / t_c")
    ax.set_ylabel("neck radius / R")
    ax.set_ylim(0, 1)
    ax.set_title("neck radius (dots), mesh resolution h (dotted), t_cup (dashed), remeshes "
                 "(thin lines), t_f (star); below: the last frame, nodes within h/2 of a "
                 "plane through the rim's axis", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)


def gamma_fits(runs: list[dict], fit_ranges: list[str]) -> dict[str, dict]:
    """t ~ Gamma^k of every :data:`FIT_KEYS` over all runs, the single-necked ones and the
    single-necked ones in each ``LO,HI`` Gamma range."""
    fits: dict[str, dict] = {"all": {}, "single_neck": {}}
    single = [r for r in runs if r["single_neck"]]
    sets = [("all", runs), ("single_neck", single)]
    for span in fit_ranges:
        lo, hi = (float(v) for v in span.split(","))
        which = f"single_neck_gamma_{lo:g}_{hi:g}"
        fits[which] = {}
        sets.append((which, [r for r in single if lo <= r["gamma"] <= hi]))
    for which, chosen in sets:
        for key in FIT_KEYS:
            pts = sorted((r["gamma"], r[key]) for r in chosen if r[key])
            fit = fits[which][key] = power_law([p[0] for p in pts], [p[1] for p in pts])
            if fit:
                print(f"{which}: {key} ~ Gamma^({fit['exponent']:.3f} +- {fit['stderr']:.3f}) "
                      f"over {fit['points']} Gamma (paper: t_f ~ Gamma^-2/3)")
    return fits


def main(folders: list[Path], figure_path: Path, json_path: Path, method: str,
         fit_ranges: list[str], columns: int) -> None:
    """``scripts/fig_folding.py``: every run summarised, the figure, the fits and the JSON."""
    runs = [summarise(f, method) for f in folders]
    figure(runs, folders, method, columns, figure_path)
    fits = gamma_fits(runs, fit_ranges)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps({"fits": fits, "paper": -2 / 3, "runs": runs}, indent=1)
                         + "\n")
    for r in runs:
        print(f"Gamma = {r['gamma']:g}: t_b {r['t_b']}, t_cup {r['t_cup']}, t_f {r['t_f']} "
              f"({LOOSE:g} h: {r[f't_f_{LOOSE:g}h']}), "
              f"t_f - t_cup {r['folding_duration_cup']}, t_f - t_s {r['folding_duration_ts']}, "
              f"closing {r['neck_closing']}, last neck {r['r_neck_last']} "
              f"(h {r['h_last']:.4f}) at t {r['t_last']:.4f}, {len(r['remeshes'])} remesh(es), "
              f"{r['rim_loops_last']} rim loop(s) in the last frame")
