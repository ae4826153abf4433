"""The paper's Fig. 5: buckling and smoothing times against Gamma with fitted exponents.

Reads tables of ``scripts/sweep.py collect``: one for t_b (a sweep that stops at first
contact, from small noise) and one for the smoothing duration t_s - t_b (a sweep run past the
end of smoothing). For t_s the bars span the values of the nine detector choices that
``collect`` refits (threshold 3/5/10% of the peak bending power, running median of 5/9/15 rows;
the points use the default 5%, 9 rows), and the summary gives the range of fitted exponents
over those choices next to the default fit's standard error. The shape detector's smoothing
duration t_cup - t_b (the first axisymmetric frame after contact, membrane_fem.analysis.cup_time)
is drawn where a run reached the cup. The paper's laws (t_b ~ Gamma^-2,
t_s ~ Gamma^-1.48) are drawn through the geometric mean of our points, for the slope only.
``scripts/fig_folding.py``'s JSON adds the single-necked folding runs that reached
t_f: the end time t_f, the duration t_f - t_cup, and the paper's t_f ~ Gamma^-2/3 through the
geometric mean of each. ``scripts/tf_mesh.py``'s JSON adds t_f extrapolated to
h -> 0 from the two finest meshes of each single-necked case, and t_f predicted on the mesh of
``tf_mesh --predict`` (the paper's 3230 vertices) from the same fitted t(h), each with bars over
the order band and its fit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
PAPER = {"t_b": -2.0, "smoothing_duration": -1.48, "folding_duration": -2.0 / 3.0}
#: Every series of the figure: summary key, marker, colour, label.
SERIES = (("t_b", "o", "C0", "$t_b$"), ("smoothing_duration", "s", "C2", "$t_s$"),
          ("cup_duration", "D", "C4", "$t_s$ (cup)"),
          ("folding_duration", "^", "C6", "$t_f$ ($-t_{cup}$)"),
          ("folding_end", "v", "C8", "$t_f$ (end time, one mesh)"),
          ("folding_end_extrapolated", "P", "k", "$t_f$, $h \\to 0$"),
          ("folding_end_predicted", "X", "0.45", "$t_f$ predicted on the paper's mesh"))


def source(path: Path) -> str:
    """A table's path as recorded: relative to the repository where it is inside it."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def regime_summary(tb: dict, ts: dict, tb_path: Path, ts_path: Path) -> dict:
    """t_b, the smoothing duration with its detector range, and the cup duration."""
    summary = {"t_b": {"source": source(tb_path), "fit": tb["fits"]["t_b"],
                       "paper": PAPER["t_b"],
                       "points": {r["gamma"]: r["t_b"] for r in tb["runs"] if r.get("t_b")}}}
    sens = ts["fits"]["smoothing_duration_sensitivity"]
    exps = [s["fit"]["exponent"] for s in sens if s["fit"] and s["fit"]["points"] >= 5]
    spread: dict[float, list[float]] = {}
    for s in sens:
        for g, d in s["durations"].items():
            spread.setdefault(float(g), []).append(d)
    summary["smoothing_duration"] = {
        "source": source(ts_path), "fit": ts["fits"]["smoothing_duration"],
        "paper": PAPER["smoothing_duration"],
        "points": {r["gamma"]: r["smoothing_duration"] for r in ts["runs"]
                   if r.get("smoothing_duration")},
        "detector_range": {g: [min(v), max(v)] for g, v in sorted(spread.items())},
        "exponent_range_over_detectors": [min(exps), max(exps)] if exps else None,
        "detectors_with_5_points": len(exps)}
    cups = {r["gamma"]: r["cup_duration"] for r in ts["runs"] if r.get("cup_duration")}
    summary["cup_duration"] = {"fit": ts["fits"].get("cup_duration"), "points": cups,
                               "paper": PAPER["smoothing_duration"],
                               "not_reached": [r["gamma"] for r in ts["runs"]
                                               if r.get("t_b") and not r.get("cup_duration")],
                               "moment_spread_last": {r["gamma"]: r.get("moment_spread_last")
                                                      for r in ts["runs"]}}
    return summary


def folding_summary(tf: dict, tf_path: Path) -> dict:
    """The folding duration t_f - t_cup and the end time t_f of the single-necked runs."""
    duration = {
        "source": source(tf_path), "fit": tf["fits"]["single_neck"]["folding_duration_cup"],
        "paper": PAPER["folding_duration"],
        # [Gamma, value] per run: a Gamma may have several seeds
        "points": [[r["gamma"], r["folding_duration_cup"]] for r in tf["runs"]
                   if r.get("folding_duration_cup") and r["single_neck"]],
        "not_single_necked": [r["gamma"] for r in tf["runs"] if not r["single_neck"]],
        "not_reached": [r["gamma"] for r in tf["runs"] if not r.get("t_f")]}
    end = {  # t_f itself, the end time (the neck at the resolution)
        "source": duration["source"],
        "fit": tf["fits"]["single_neck"]["t_f"], "paper": PAPER["folding_duration"],
        "points": [[r["gamma"], r["t_f"]] for r in tf["runs"]
                   if r.get("t_f") and r["single_neck"]]}
    return {"folding_duration": duration, "folding_end": end}


def tf_mesh_summary(tm: dict, tm_path: Path) -> dict:
    """t_f extrapolated to h -> 0 and predicted on the paper's mesh (``tf_mesh``'s JSON)."""
    cases = [c for c in tm["cases"].values() if all(r["single_neck"] for r in c["runs"])]
    fits = tm.get("gamma_fits", {}).get("t_f", {})
    src = source(tm_path)

    def series(values: list, fit: str) -> dict:
        """Points (the order band's middle), bars (its ends) and fits of tf_mesh's t_f."""
        band = [fits.get(f"{fit} {e}") for e in ("low", "high")]
        return {"source": src, "paper": PAPER["folding_duration"],
                "order_band": tm.get("order_band"), "fit": fits.get(f"{fit} mid"),
                "exponent_over_order_band": [f["exponent"] for f in band] if all(band)
                else None,
                "points": [[g, e["mid"]] for g, e in values],
                "bars": {g: sorted([e["low"], e["high"]]) for g, e in values}}

    ext = sorted((c["runs"][0]["gamma"], c["two_mesh"]["t_f"]) for c in cases
                 if c["two_mesh"].get("t_f", {}).get("mid") is not None)
    out = {"folding_end_extrapolated": {**series(ext, "extrapolated, order"),
                                        "meshes": sorted({tuple(e[1]["meshes"]) for e in ext})}}
    pred = [c for c in cases if c.get("at_mesh") and c["at_mesh"]["t_f"]["mid"] is not None]
    if pred:  # t_f on the paper's mesh, from each case's fitted t(h) (tf_mesh --predict)
        nv = pred[0]["at_mesh"]["vertices"]
        out["folding_end_predicted"] = {
            **series(sorted((c["runs"][0]["gamma"], c["at_mesh"]["t_f"]) for c in pred),
                     f"at {nv} vertices, order"), "vertices": nv}
    return out


def figure(summary: dict, path: Path) -> None:
    """Every series of the summary against Gamma, its fit and the paper's slope."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.8, 3.8))
    drawn: set[float] = set()
    for key, marker, color, label in SERIES:
        s = summary.get(key)
        if s is None or not s["points"]:
            continue
        pts = s["points"]
        pairs = sorted(pts.items()) if isinstance(pts, dict) else sorted(map(tuple, pts))
        g = np.array([p[0] for p in pairs])
        y = np.array([p[1] for p in pairs])
        if key in ("smoothing_duration", "folding_end_extrapolated", "folding_end_predicted"):
            rng = s["detector_range" if key == "smoothing_duration" else "bars"]
            lo = np.array([rng[x][0] for x in g])
            hi = np.array([rng[x][1] for x in g])
            ax.errorbar(g, y, yerr=[y - lo, hi - y], fmt=marker, ms=5, capsize=2, color=color,
                        label=label)
        else:
            ax.loglog(g, y, marker, ms=5, color=color, label=label)
        f = s["fit"]
        if f and len(g) >= 3:
            ax.loglog(g, f["prefactor"] * g ** f["exponent"], "--", lw=1, color=color,
                      label=f"fit $\\Gamma^{{{f['exponent']:.2f}\\pm{f['stderr']:.2f}}}$")
        if key == "cup_duration":
            continue  # the same paper law as the energy detector's t_s
        mid = np.exp(np.mean(np.log(g))), np.exp(np.mean(np.log(y)))
        ax.loglog(g, mid[1] * (g / mid[0]) ** s["paper"], ":", color="0.4", lw=1,
                  label=None if s["paper"] in drawn else f"paper $\\Gamma^{{{s['paper']:.3g}}}$")
        drawn.add(s["paper"])  # one legend entry per paper law
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$\Gamma$")
    ax.set_ylabel(r"$t / t_c$")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)


def main(tb: Path, ts: Path, tf: Path, tf_mesh: Path, figure_path: Path,
         json_path: Path) -> None:
    """``scripts/fig_timescales.py``: the summary of the tables (``tf`` and ``tf_mesh`` where
    they exist) to JSON, printed, and the figure."""
    summary = regime_summary(json.loads(tb.read_text()), json.loads(ts.read_text()), tb, ts)
    if tf.exists():
        summary.update(folding_summary(json.loads(tf.read_text()), tf))
    if tf_mesh.exists():
        summary.update(tf_mesh_summary(json.loads(tf_mesh.read_text()), tf_mesh))
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=1))
    figure(summary, figure_path)
