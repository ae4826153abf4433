"""Mesh convergence of folding: the neck's narrowing on several meshes, for one Gamma and seed.

Reads the run summaries that ``scripts/fig_folding.py`` writes (its JSON keeps each run's neck
radius per frame, so runs whose folders are gone still count), compares each case's runs
(:mod:`membrane_fem.analysis.mesh_convergence`: crossings of fixed radii, three-mesh Richardson,
two-mesh extrapolation over an order band, the values on a finer mesh, the backtest and the
fits against Gamma), prints them, draws one panel per case (the neck radius on each mesh, h,
t_f) and one of t_f against Gamma, and writes the JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from membrane_fem.analysis import mesh_convergence as mc
from membrane_fem.analysis.fits import band_bars
from membrane_fem.analysis.neck import neck_radii


def load_cases(specs: list[str], radii: list[float]) -> dict[str, list[dict]]:
    """The runs of every CASE,VERTICES,JSON,FOLDER spec, by case."""
    cases: dict[str, list[dict]] = {}
    loaded: dict[str, dict] = {}
    for spec in specs:
        try:
            case, vertices, path, folder = spec.split(",")
        except ValueError:
            raise SystemExit(f"tf_mesh: {spec!r} is not CASE,VERTICES,JSON,FOLDER") from None
        if path not in loaded:
            if not Path(path).is_file():
                raise SystemExit(f"tf_mesh: {spec!r}: no JSON {path!r}")
            loaded[path] = json.loads(Path(path).read_text())
        found = [r for r in loaded[path]["runs"] if r["folder"] == folder]
        if not found:
            raise SystemExit(f"tf_mesh: {path} has no run {folder!r}")
        cases.setdefault(case, []).append(mc.case_run(found[0], int(vertices), path, folder,
                                                      radii))
    return cases


def parse_band(order: str) -> tuple[float, float]:
    """``--order LO,HI`` as a band of positive orders."""
    try:
        lo, hi = sorted(float(v) for v in order.split(","))
    except ValueError:
        raise SystemExit(f"tf_mesh: --order {order!r} is not LO,HI") from None
    if lo <= 0:
        raise SystemExit(f"tf_mesh: --order {order!r}: orders must be positive")
    return lo, hi


def report(case: str, o: dict, keys: list[str]) -> None:
    """One case's times on each mesh, its Richardson values, two-mesh band and prediction."""
    runs = o["runs"]
    print(f"{case}:")
    for r in runs:
        print(f"  {r['vertices']:5d} vertices (h {r['h']:.4f}): " + ", ".join(
            f"{k} {r[k]:.4f}" if r[k] is not None else f"{k} -" for k in keys))
    for k, c in o["richardson"].items():
        if c:
            print(f"  {k}: order {c['order']:.2f}, extrapolated {c['extrapolated']:.4f}, "
                  f"finest mesh off by {c['error_finest']:+.4f}")
    for k, e in o["two_mesh"].items():
        if e["mid"] is not None:
            print(f"  {k}: two-mesh ({e['meshes'][0]}/{e['meshes'][1]}), order "
                  f"{e['order_band'][0]:.2f}-{e['order_band'][1]:.2f}: {e['mid']:.4f} "
                  f"({e['high']:.4f} - {e['low']:.4f})")
    if o.get("at_mesh") and o["at_mesh"]["t_f"]["mid"] is not None:
        a = o["at_mesh"]
        three = a["t_f"]["three-mesh"]
        print(f"  t_f at {a['vertices']} vertices (h {a['h']:.4f}): "
              + (f"{three:.4f} (three-mesh), " if three is not None else "")
              + f"{a['t_f']['mid']:.4f} ({a['t_f']['high']:.4f} - {a['t_f']['low']:.4f})")


def report_fits(check: dict | None, fits: dict) -> None:
    """The backtest and every fit against Gamma."""
    if check:
        print("backtest, the finest mesh's t_f predicted from the two coarser: " + ", ".join(
            f"Gamma {r['gamma']:g} {r['error_mid']:+.1%}" for r in check["cases"])
            + f"; k {check['fit_predicted_mid']['exponent']:.3f} predicted, "
            f"{check['fit_run']['exponent']:.3f} run")
    for k, fit in fits.items():
        for which, f in fit.items():
            if f:
                print(f"{k} ~ Gamma^({f['exponent']:.3f} +- {f['stderr']:.3f}) over "
                      f"{f['points']} Gamma: {which}")


def figure(out: dict, radii: list[float], fits: dict, path: Path) -> None:
    """One panel per case (the neck radius on each mesh, h dotted, t_f starred) and the
    t_f-against-Gamma panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ncol = min(3, len(out) + 1)
    nrow = -(-(len(out) + 1) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.5 * ncol, 4.2 * nrow), squeeze=False)
    for ax in axes.flat[len(out) + 1:]:
        ax.set_visible(False)
    meshes = sorted({r["vertices"] for o in out.values() for r in o["runs"]})
    for ax, (case, o) in zip(axes.flat, out.items(), strict=False):
        for r in o["runs"]:
            k = meshes.index(r["vertices"])  # one colour per mesh in every panel
            t = np.array(r["neck"]["t"])
            rn = neck_radii(r["neck"])
            ax.plot(t, rn, ".-", ms=3, lw=0.8, color=f"C{k}",
                    label=f"{r['vertices']} vertices (h = {r['h']:.3f})")
            ax.axhline(r["h"], ls=":", lw=0.8, color=f"C{k}")
            if r["t_f"]:
                ax.plot([r["t_f"]], [r["h"]], "*", ms=11, color=f"C{k}")
        for r0 in radii:
            ax.axhline(r0, color="0.8", lw=0.5, zorder=0)
        ax.set_ylim(0, 1)
        ax.set_xlabel("t / t_c")
        ax.set_ylabel("neck radius / R")
        ax.set_title(f"{case}: neck radius, h (dotted), t_f (star)", fontsize=9)
        ax.legend(fontsize=8)
    gamma_panel(axes.flat[len(out)], out, fits, "t_f")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)


def band_series(ax, values: list, fit: dict | None, label: str, **style) -> tuple:
    """Draw (Gamma, {low, mid, high}) points with their order-band bars and their fitted law;
    returns Gamma, the middles and the Gamma grid of the law."""
    g = np.array([e[0] for e in values])
    mid = np.array([e[1]["mid"] for e in values])
    lab = label + (f": k = {fit['exponent']:.2f} ± {fit['stderr']:.2f}" if fit else "")
    ax.errorbar(g, mid, yerr=band_bars(values), ms=5, capsize=3, label=lab, **style)
    gg = np.geomspace(g.min(), g.max(), 20)
    if fit:
        ax.plot(gg, fit["prefactor"] * gg ** fit["exponent"], "-", color=style["color"], lw=0.8)
    return g, mid, gg


def gamma_panel(ax, out: dict, fits: dict, key: str) -> None:
    """``key`` against Gamma: each mesh, the three-mesh values, the two-mesh extrapolation and
    the prediction on the ``--predict`` mesh (bars: the order band), the fitted laws and the
    paper's Gamma^(-2/3)."""
    cases = mc.single_necked(out)
    meshes = sorted({r["vertices"] for o in out.values() for r in o["runs"]})  # as the panels
    for k, nv in enumerate(meshes):
        pts = sorted((r["gamma"], r[key]) for o in cases for r in o["runs"]
                     if r["vertices"] == nv and r[key] is not None)
        f = fits[key].get(f"{nv} vertices")
        lab = f"{nv} v" + (f": k = {f['exponent']:.2f} ± {f['stderr']:.2f}" if f else "")
        if pts:
            ax.plot(*zip(*pts, strict=True), "o", ms=5, color=f"C{k}", label=lab)
    three = sorted((o["runs"][0]["gamma"], o["richardson"][key]["extrapolated"]) for o in cases
                   if o["richardson"].get(key))
    if three:
        ax.plot(*zip(*three, strict=True), "D", mfc="none", mec="k", ms=8,
                label="three-mesh Richardson")
    ext = sorted((o["runs"][0]["gamma"], o["two_mesh"][key]) for o in cases
                 if o["two_mesh"].get(key) and o["two_mesh"][key]["mid"] is not None)
    if ext:
        g, mid, gg = band_series(ax, ext, fits[key].get("extrapolated, order mid"),
                                 "extrapolated (2 finest)", fmt="s", color="k")
        ax.plot(gg, mid[np.argmin(np.abs(g - 1))] * gg ** (-2 / 3), "k:", lw=0.8,
                label="Γ^(-2/3) (paper)")
    pcases = [o for o in cases if o.get("at_mesh") and o["at_mesh"][key]["mid"] is not None]
    pred = sorted((o["runs"][0]["gamma"], o["at_mesh"][key]) for o in pcases)
    if pred:
        nv = pcases[0]["at_mesh"]["vertices"]
        band_series(ax, pred, fits[key].get(f"at {nv} vertices, order mid"),
                    f"predicted at {nv} v", fmt="^", color="0.4", mfc="none")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("Γ")
    ax.set_ylabel(f"{key} / t_c")
    ax.set_title(f"{key} against Γ (single-necked cases)", fontsize=9)
    ax.legend(fontsize=7)


def main(specs: list[str], radii: list[float], order: str | None, predict: int,
         figure_path: Path, json_path: Path) -> None:
    """``scripts/tf_mesh.py``: the cases compared, printed, drawn and written."""
    if predict <= 0:
        raise SystemExit(f"tf_mesh: --predict {predict}: a vertex count must be positive")
    keys = mc.time_keys(radii)
    out = mc.convergence(load_cases(specs, radii), keys)
    fit_keys = [k for k in keys if k not in ("t_b", "t_cup")]  # the neck times and t_f
    band = parse_band(order) if order is not None else mc.order_band(out, fit_keys)
    for case, o in out.items():
        mc.band_estimates(o, fit_keys, band, predict)
        report(case, o, keys)
    fits = mc.gamma_fits(out, fit_keys)
    check = mc.backtest(out, band) if band is not None else None
    report_fits(check, fits)
    figure(out, radii, fits, figure_path)
    for o in out.values():
        for r in o["runs"]:
            del r["neck"]  # it is in the JSON it came from
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps({"radii": radii, "order_band": band, "cases": out,
                                     "gamma_fits": fits, "backtest": check, "paper": -2 / 3},
                                    indent=1) + "\n")
