"""Mesh convergence of folding: one Gamma and seed run on several meshes, compared.

A case is the same run on several meshes; each run is a summary of
:mod:`membrane_fem.figures.folding` (its JSON keeps the neck radius per frame). Per run: t_b,
t_cup, the times at which the neck's final narrowing passes fixed radii (``t_neck_<r>``,
:func:`membrane_fem.analysis.neck.crossing`) and t_f. Per case:

- with three meshes, the observed order p and the extrapolated value t* of each time from
  t(h) = t* + c h^p (:func:`~membrane_fem.analysis.fits.richardson`, with the meshes' own h;
  only when the differences shrink and keep their sign);
- with two or more, a two-mesh extrapolation of the neck times and t_f from the two finest
  meshes at the orders of a band (its low end, middle and high end), by default the band of
  orders the three-mesh cases observed, and each time on a finer mesh that was not run (h scaled
  from the finest mesh as h ~ vertices^(-1/2)) from the same fitted t(h).

Over the cases whose runs all end single-necked: t ~ Gamma^k fitted to each mesh's raw times, to
the three-mesh values, to the two-mesh extrapolation and to the predicted times
(:func:`gamma_fits`), and the prediction checked where the answer is known (:func:`backtest`).
"""

from __future__ import annotations

from membrane_fem.analysis.fits import (
    at_mesh,
    band_orders,
    finer_h,
    fit_pairs,
    power_law,
    richardson,
    two_mesh,
)
from membrane_fem.analysis.neck import crossing


def case_run(run: dict, vertices: int, path: str, folder: str, radii: list[float]) -> dict:
    """One mesh's entry of a case, from the folding summary ``run`` (read from ``path``)."""
    times = {f"t_neck_{r0:g}": crossing(run, r0) for r0 in radii}
    return {"vertices": vertices, "json": path, "folder": folder, "gamma": run["gamma"],
            "seed": run.get("seed"), "h": run["h_last"], "single_neck": run["single_neck"],
            "t_b": run["t_b"], "t_cup": run["t_cup"], **times, "t_f": run["t_f"],
            "neck": run["neck"]}


def time_keys(radii: list[float]) -> list[str]:
    """The times compared: t_b, t_cup, each neck crossing and t_f."""
    return ["t_b", "t_cup"] + [f"t_neck_{r0:g}" for r0 in radii] + ["t_f"]


def convergence(cases: dict[str, list[dict]], keys: list[str]) -> dict[str, dict]:
    """Each case's runs by vertex count, with the three-mesh Richardson values of ``keys``."""
    out = {}
    for case, runs in cases.items():
        runs.sort(key=lambda r: r["vertices"])
        conv = {}
        if len(runs) == 3:
            h = [r["h"] for r in runs]
            conv = {k: richardson(h, [r[k] for r in runs]) for k in keys}
        out[case] = {"runs": runs, "richardson": conv}
    return out


def order_band(out: dict[str, dict], keys: list[str]) -> tuple[float, float] | None:
    """The lowest and highest order that the three-mesh cases observed for any of ``keys``."""
    orders = [c["richardson"][k]["order"] for c in out.values() for k in keys
              if c["richardson"].get(k)]
    return (min(orders), max(orders)) if orders else None


def band_estimates(o: dict, keys: list[str], band: tuple[float, float] | None,
                   predict: int) -> None:
    """A case's two-mesh extrapolation of ``keys`` over the order band (``two_mesh``) and their
    values on the ``predict``-vertex mesh (``at_mesh``), into the case ``o``."""
    runs, conv = o["runs"], o["richardson"]
    h = [r["h"] for r in runs]
    o["two_mesh"] = {}
    for k in keys if band is not None and len(runs) >= 2 else []:
        o["two_mesh"][k] = {"order_band": list(band),
                            "meshes": [r["vertices"] for r in runs[-2:]],
                            **{end: two_mesh(h, [r[k] for r in runs], p)
                               for end, p in band_orders(band)}}
    if o["two_mesh"]:
        h_new = finer_h(h[-1], runs[-1]["vertices"], predict)
        o["at_mesh"] = {"vertices": predict, "h": h_new}
        for k in keys:
            v = [r[k] for r in runs]
            o["at_mesh"][k] = {
                "three-mesh": at_mesh(h, v, conv[k]["order"], h_new) if conv.get(k) else None,
                **{end: at_mesh(h, v, p, h_new) for end, p in band_orders(band)}}


def single_necked(out: dict) -> list[dict]:
    """The cases whose runs all end in the paper's single-necked shape (the ones fitted)."""
    return [o for o in out.values() if all(r["single_neck"] for r in o["runs"])]


def gamma_fits(out: dict, keys: list[str]) -> dict:
    """t ~ Gamma^k over the single-necked cases: per mesh (raw times), the three-mesh
    Richardson values (cases with three meshes), the two-mesh extrapolation and the values
    predicted on a finer mesh."""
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


def backtest(out: dict, band: tuple[float, float], key: str = "t_f") -> dict | None:
    """The prediction checked where the answer is known: each single-necked three-mesh case's
    finest-mesh ``key`` predicted from its two coarser meshes alone (``at_mesh`` over the
    order band, h scaled as for the prediction), against the value run; and the Gamma fit of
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
