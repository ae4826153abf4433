"""Mesh convergence of folding: the neck's narrowing on several meshes, for one Gamma and seed.

Reads the run summaries that ``scripts/fig_folding.py`` writes (its JSON keeps each run's neck
radius per frame, so runs whose folders are gone still count) and compares, per case, the same
run on several meshes: t_b, t_cup, the times at which the neck's final narrowing passes fixed
radii (``--radii``; linear interpolation between the two frames around the crossing, in the
last stretch before t_f in which the neck stays below the radius, as ``fig_folding``'s t_0.3),
and t_f (the neck at the mesh's own resolution h); a run that has not reached t_f gives
the crossings it has made so far. With three meshes it also gives the observed
order p and the extrapolated value t* of each time from t(h) = t* + c h^p (three-point
Richardson with the meshes' own h; only when the differences shrink and keep their sign).

Every case with two or more meshes also gets a two-mesh extrapolation of its neck times and t_f
from its two finest meshes with the order taken as known: the band of orders that the
three-mesh cases observed for any of these times (``--order LO,HI`` sets it instead),
extrapolated at both ends and at the middle.
Where a case has three meshes the two estimates can be compared. The same fitted t(h) also
gives each time on a finer mesh that was not run (``--predict VERTICES``, default 3230, the
paper's mesh; h scaled from the finest mesh as h ~ VERTICES^(-1/2)): t_f there is the paper's
own quantity, a neck reaching that mesh's resolution, which differs from t* at h -> 0. The
JSON's ``backtest`` checks the step where the answer is known: each three-mesh case's finest
t_f predicted from its two coarser meshes, against the run. Over the
cases (one Gamma and seed each) whose runs all end single-necked, the script fits t ~ Gamma^k
to each mesh's raw times, to the three-mesh values, to the two-mesh extrapolation and to the
predicted times (``sweep.power_law``: slope and standard error; the two-mesh fit at both ends
of the order band gives the band of k).

Usage (each RUN is CASE,VERTICES,JSON,FOLDER: a label, the mesh's vertex count, a fig_folding
JSON and the run's folder as recorded in it):
    ./mf python scripts/tf_mesh.py RUN [RUN ...] [--radii 0.4,0.3,0.2,0.15] [--order LO,HI] \\
        [--predict 3230] [--figure results/figures/tf_mesh.png] \\
        [--json results/benchmarks/tf_mesh.json]
(the tracked files only with ``--figure docs/figures/tf_mesh.png --json
docs/benchmarks/tf_mesh.json``)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from fig_folding import final_narrowing, neck_radii  # noqa: E402  (the same final narrowing)
from sweep import power_law  # noqa: E402  (the fit of every Gamma sweep)

ROOT = Path(__file__).resolve().parents[1]


def crossing(run: dict, r0: float) -> float | None:
    """The time the neck's final narrowing passes ``r0`` (None: it never gets below ``r0``).

    The final narrowing is the last stretch before t_f, or before the last frame for a run that
    has not reached t_f (one still running, or stopped: its crossings so far)."""
    t, r = np.array(run["neck"]["t"]), neck_radii(run["neck"])
    k = final_narrowing(t, r, t[-1] if run["t_f"] is None else run["t_f"], r0)
    if k is None:
        return None
    if k == 0 or not np.isfinite(r[k - 1]):
        return float(t[k])
    return float(np.interp(r0, [r[k], r[k - 1]], [t[k], t[k - 1]]))


def richardson(h: list[float], v: list[float]) -> dict | None:
    """t* and p of v = t* + c h^p through three (h, v), h decreasing; None if not convergent."""
    if len(h) != 3 or any(x is None for x in v):
        return None
    d1, d2 = v[0] - v[1], v[1] - v[2]
    if d1 == 0 or d2 == 0 or (d1 > 0) != (d2 > 0) or abs(d2) >= abs(d1):
        return None
    # solve (h0^p - h1^p) / (h1^p - h2^p) = d1 / d2 for p by bisection (exact for h ratios unequal)
    def f(p: float) -> float:
        return (h[0] ** p - h[1] ** p) / (h[1] ** p - h[2] ** p) - d1 / d2

    lo, hi = 0.05, 12.0
    if f(lo) * f(hi) > 0:
        return None
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(lo) * f(mid) > 0 else (lo, mid)
    p = 0.5 * (lo + hi)
    c = d2 / (h[1] ** p - h[2] ** p)
    return {"order": p, "extrapolated": v[2] - c * h[2] ** p,
            "error_finest": c * h[2] ** p}


def two_mesh(h: list[float], v: list[float | None], order: float) -> float | None:
    """t* of v = t* + c h^order through the last two (h, v), h decreasing (None if missing)."""
    if len(h) < 2 or v[-1] is None or v[-2] is None:
        return None
    r = (h[-1] / h[-2]) ** order
    return v[-1] - (v[-2] - v[-1]) * r / (1 - r)


def at_mesh(h: list[float], v: list[float | None], order: float, h_new: float) -> float | None:
    """v at resolution ``h_new`` from v = t* + c h^order through the last two (h, v), h
    decreasing (None if missing). With the three-mesh order it is the three-point fit's value."""
    t_star = two_mesh(h, v, order)
    if t_star is None:
        return None
    return t_star + (v[-1] - t_star) * (h_new / h[-1]) ** order


def fit_pairs(pts: list[tuple[float, float]]) -> dict | None:
    """t ~ Gamma^k through (Gamma, t) pairs (``sweep.power_law``)."""
    return power_law([p[0] for p in pts], [p[1] for p in pts])


def finer_h(h: float, vertices: int, target: int) -> float:
    """The resolution of a ``target``-vertex mesh, scaled from one of ``vertices`` with h
    (h ~ vertices^(-1/2))."""
    return h * (vertices / target) ** 0.5


def band_orders(band: tuple[float, float]) -> list[tuple[str, float]]:
    """The orders at which every band estimate is made: its low end, middle and high end."""
    lo, hi = band
    return [("low", lo), ("mid", 0.5 * (lo + hi)), ("high", hi)]


def backtest(out: dict, band: tuple[float, float], key: str = "t_f") -> dict | None:
    """The prediction checked where the answer is known: each single-necked three-mesh case's
    finest-mesh ``key`` predicted from its two coarser meshes alone (:func:`at_mesh` over the
    order band, h scaled as for ``--predict``), against the value run; and the Gamma fit of
    the predicted values against that of the run ones."""
    rows = []
    for o in single_necked(out):
        runs = o["runs"]
        if len(runs) != 3 or any(r[key] is None for r in runs):
            continue
        h, v = [r["h"] for r in runs[:2]], [r[key] for r in runs[:2]]
        h_new = finer_h(h[1], runs[1]["vertices"], runs[2]["vertices"])
        pred = {end: at_mesh(h, v, p, h_new) for end, p in band_orders(band)}
        rows.append({"gamma": runs[0]["gamma"], "vertices": runs[2]["vertices"],
                     "run": runs[2][key], **pred, "error_mid": pred["mid"] / runs[2][key] - 1})
    if len(rows) < 2:
        return None
    g = [r["gamma"] for r in rows]
    return {"key": key, "cases": rows,
            "fit_run": power_law(g, [r["run"] for r in rows]),
            **{f"fit_predicted_{end}": power_law(g, [r[end] for r in rows])
               for end in ("low", "mid", "high")}}


def order_band(out: dict[str, dict], keys: list[str]) -> tuple[float, float] | None:
    """The lowest and highest order that the three-mesh cases observed for any of ``keys``."""
    orders = [c["richardson"][k]["order"] for c in out.values() for k in keys
              if c["richardson"].get(k)]
    return (min(orders), max(orders)) if orders else None


def single_necked(out: dict) -> list[dict]:
    """The cases whose runs all end in the paper's single-necked shape (the ones fitted)."""
    return [o for o in out.values() if all(r["single_neck"] for r in o["runs"])]


def gamma_fits(out: dict, keys: list[str]) -> dict:
    """t ~ Gamma^k over the single-necked cases: per mesh (raw times), the three-mesh
    Richardson values (cases with three meshes) and the two-mesh extrapolation."""
    cases = single_necked(out)
    fits: dict[str, dict] = {}
    for key in keys:
        fit: dict[str, dict | None] = {}
        for nv in sorted({r["vertices"] for o in cases for r in o["runs"]}):
            pts = sorted((r["gamma"], r[key]) for o in cases for r in o["runs"]
                         if r["vertices"] == nv and r[key] is not None)
            fit[f"{nv} vertices"] = fit_pairs(pts)
        pts = sorted((o["runs"][0]["gamma"], o["richardson"][key]["extrapolated"]) for o in cases
                     if o["richardson"].get(key))
        fit["three-mesh Richardson"] = fit_pairs(pts)
        for end in ("low", "mid", "high"):
            pts = sorted((o["runs"][0]["gamma"], o["two_mesh"][key][end]) for o in cases
                         if o["two_mesh"].get(key) and o["two_mesh"][key][end] is not None)
            fit[f"extrapolated, order {end}"] = fit_pairs(pts)
        predicted = [o for o in cases if o.get("at_mesh")]
        for which in ("three-mesh", "low", "mid", "high") if predicted else ():
            pts = sorted((o["runs"][0]["gamma"], o["at_mesh"][key][which]) for o in predicted
                         if o["at_mesh"][key][which] is not None)
            if pts:
                nv = predicted[0]["at_mesh"]["vertices"]
                label = "three-mesh" if which == "three-mesh" else f"order {which}"
                fit[f"at {nv} vertices, {label}"] = fit_pairs(pts)
        fits[key] = fit
    return fits


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="CASE,VERTICES,JSON,FOLDER")
    ap.add_argument("--radii", default="0.4,0.3,0.2,0.15")
    ap.add_argument("--order", default=None,
                    help="LO,HI: the order band of the two-mesh extrapolation (default: the "
                    "orders the three-mesh cases observed)")
    ap.add_argument("--predict", type=int, default=3230,
                    help="VERTICES: the mesh to predict each time on from its fitted t(h) "
                    "(default: 3230, the paper's mesh)")
    ap.add_argument("--figure", type=Path, default=ROOT / "results" / "figures" / "tf_mesh.png")
    ap.add_argument("--json", type=Path, default=ROOT / "results" / "benchmarks" / "tf_mesh.json")
    args = ap.parse_args()
    radii = [float(v) for v in args.radii.split(",")]
    if args.predict <= 0:
        raise SystemExit(f"tf_mesh: --predict {args.predict}: a vertex count must be positive")
    cases: dict[str, list[dict]] = {}
    loaded: dict[str, dict] = {}
    for spec in args.runs:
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
        run = found[0]
        times = {f"t_neck_{r0:g}": crossing(run, r0) for r0 in radii}
        cases.setdefault(case, []).append({
            "vertices": int(vertices), "json": path, "folder": folder, "gamma": run["gamma"],
            "seed": run.get("seed"), "h": run["h_last"], "single_neck": run["single_neck"],
            "t_b": run["t_b"], "t_cup": run["t_cup"], **times, "t_f": run["t_f"],
            "neck": run["neck"]})
    keys = ["t_b", "t_cup"] + [f"t_neck_{r0:g}" for r0 in radii] + ["t_f"]
    out = {}
    for case, runs in cases.items():
        runs.sort(key=lambda r: r["vertices"])
        conv = {}
        if len(runs) == 3:
            h = [r["h"] for r in runs]
            conv = {k: richardson(h, [r[k] for r in runs]) for k in keys}
        out[case] = {"runs": runs, "richardson": conv}
    fit_keys = [k for k in keys if k not in ("t_b", "t_cup")]  # the neck times and t_f
    band = order_band(out, fit_keys)
    if args.order is not None:
        try:
            lo, hi = sorted(float(v) for v in args.order.split(","))
        except ValueError:
            raise SystemExit(f"tf_mesh: --order {args.order!r} is not LO,HI") from None
        if lo <= 0:
            raise SystemExit(f"tf_mesh: --order {args.order!r}: orders must be positive")
        band = (lo, hi)
    for case, o in out.items():
        runs, conv = o["runs"], o["richardson"]
        h = [r["h"] for r in runs]
        o["two_mesh"] = {}
        for k in fit_keys if band is not None and len(runs) >= 2 else []:
            o["two_mesh"][k] = {"order_band": list(band),
                                "meshes": [r["vertices"] for r in runs[-2:]],
                                **{end: two_mesh(h, [r[k] for r in runs], p)
                                   for end, p in band_orders(band)}}
        if o["two_mesh"]:
            h_new = finer_h(h[-1], runs[-1]["vertices"], args.predict)
            o["at_mesh"] = {"vertices": args.predict, "h": h_new}
            for k in fit_keys:
                v = [r[k] for r in runs]
                o["at_mesh"][k] = {
                    "three-mesh": at_mesh(h, v, conv[k]["order"], h_new) if conv.get(k) else None,
                    **{end: at_mesh(h, v, p, h_new) for end, p in band_orders(band)}}
        print(f"{case}:")
        for r in runs:
            print(f"  {r['vertices']:5d} vertices (h {r['h']:.4f}): " + ", ".join(
                f"{k} {r[k]:.4f}" if r[k] is not None else f"{k} -" for k in keys))
        for k, c in conv.items():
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
    fits = gamma_fits(out, fit_keys)
    check = backtest(out, band) if band is not None else None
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
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=130)
    for o in out.values():
        for r in o["runs"]:
            del r["neck"]  # it is in the JSON it came from
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"radii": radii, "order_band": band, "cases": out,
                                     "gamma_fits": fits, "backtest": check, "paper": -2 / 3},
                                    indent=1) + "\n")


def band_bars(values: list) -> np.ndarray:
    """Error bars (below, above) of (Gamma, {low, mid, high}) points: mid to either end."""
    return np.array([[e["mid"] - min(e["low"], e["high"]) for _, e in values],
                     [max(e["low"], e["high"]) - e["mid"] for _, e in values]])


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
    cases = single_necked(out)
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


if __name__ == "__main__":
    main()
