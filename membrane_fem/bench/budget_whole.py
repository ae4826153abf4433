"""The power budget over a whole run, interval by interval, in both of its forms.

For each interval [t_k, t_{k+1}] of the given edges (default: 0, t_b, t_s where the run has them,
and its last row: t_f for a run stopped by ``time.stop_at_neck``) and for the whole run, from
the run's ``timeseries.csv``:

- the instantaneous form (the analysis issue's criterion): max |residual| over the interval as
  a fraction of the whole run's max D, the interval's own max D, and int |residual| dt /
  int D dt (``membrane_fem.analysis.budget_closure`` is the whole run's maximum);
- the integral form (``membrane_fem.analysis.budget_integral``): each energy's change minus the
  integral of its rate (``jump_b``, ``jump_p``, ``jump_c``; trapezoidal, and ``*_left`` with
  each row's powers over its own step), and ``unaccounted`` =
  dF + int D dt - int area_power dt as a fraction of int D dt. What the residual cannot see,
  because it happens between rows, shows here: the contact model changing (pairs crossing r_c),
  redistribution and remeshing passes;
- the residual with E_c's own rate instead of the contact force's power: per step n, the
  trapezoidal mean over rows n and n + 1 of D + dE_b + dE_p - area_power plus
  (E_c^{n+1} - E_c^n) / dt_n; its maximum over max D and its median over the step's own D.

Remeshes and resumes (``meta.json``'s ``remeshes`` and ``resumed`` records) are listed with their
steps and times.

The figure draws D and |residual| over time (top) and, per energy, the running change minus
the running integral of its rate (bottom).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from membrane_fem import analysis


def intervals(ts: dict[str, np.ndarray], edges: list[float]) -> list[dict[str, float]]:
    """Both forms of the budget over each interval of ``edges`` and over the whole run."""
    t, d, res = ts["t"], ts["D"], ts["residual"]
    max_d = float(np.abs(d).max())
    out = []
    spans = list(zip(edges[:-1], edges[1:], strict=True)) + [(edges[0], edges[-1])]
    for a, b in spans:
        sel = (t >= a - 1e-12) & (t <= b + 1e-12)
        if sel.sum() < 2:
            continue
        tt = t[sel]
        w = np.diff(tt)
        row = {"t0": float(tt[0]), "t1": float(tt[-1]), "rows": int(sel.sum()),
               "max_D": float(np.abs(d[sel]).max()),
               "max_residual_over_run_max_D": float(np.abs(res[sel]).max() / max_d),
               "int_abs_residual_over_int_D": float(
                   np.sum(0.5 * (np.abs(res[sel][1:]) + np.abs(res[sel][:-1])) * w)
                   / np.sum(0.5 * (d[sel][1:] + d[sel][:-1]) * w)),
               "min_dt": float(ts["dt"][sel].min()), "max_dt": float(ts["dt"][sel].max())}
        # the residual with E_c's own rate: per step n (rows n and n + 1), the trapezoidal mean
        # of D + dE_b + dE_p - area_power plus the forward difference of E_c over the step
        i = np.flatnonzero(sel)
        mean = 0.5 * (ts["D"][i][1:] + ts["D"][i][:-1])
        other = ts["D"] + ts["dE_b"] + ts["dE_p"] - ts["area_power"]
        r_ec = 0.5 * (other[i][1:] + other[i][:-1]) + np.diff(ts["E_c"][i]) / w
        row["max_residual_ec_by_differences_over_run_max_D"] = float(np.abs(r_ec).max() / max_d)
        row["median_residual_ec_by_differences_over_step_D"] = float(np.median(
            np.abs(r_ec) / np.maximum(mean, 1e-300)))
        row.update({k: v for k, v in analysis.budget_integral(ts, a, b).items()
                    if k not in ("t0", "t1", "rows")})
        left = analysis.budget_integral(ts, a, b, rule="left")
        row.update({f"{k}_left": left[k] for k in ("jump_b", "jump_p", "jump_c",
                                                   "unaccounted_fraction")})
        out.append(row)
    return out


def segments(folder: Path) -> list[dict[str, float | str]]:
    """The remeshes and resumes of a run (``meta.json``), by step: where the shape's mesh or
    the run's process changed."""
    path = folder / "meta.json"
    meta = json.loads(path.read_text()) if path.is_file() else {}
    out = [{"kind": kind, "step": int(r["step"]), "t": float(r["t"])}
           for kind, key in (("remesh", "remeshes"), ("resume", "resumed"))
           for r in meta.get(key, [])]
    return sorted(out, key=lambda r: (r["step"], r["kind"]))


def figure(ts: dict[str, np.ndarray], edges: list[float], path: Path, title: str) -> None:
    """D and |residual| (log scale) and the running unaccounted energy per term."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = ts["t"]
    fig, (a0, a1) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    a0.semilogy(t, np.abs(ts["D"]), lw=0.8, label="D")
    a0.semilogy(t, np.maximum(np.abs(ts["residual"]), 1e-12), lw=0.6,
                label="|D + dE_b + dE_p + dE_c - area power|")
    a0.axhline(0.01 * np.abs(ts["D"]).max(), color="k", ls=":", lw=0.8, label="1% of max D")
    a0.set_ylabel("power (κ_b / t_c)")
    a0.legend(fontsize=8, loc="lower left")
    w = np.diff(t)
    for k, label in (("b", "E_b"), ("p", "E_p"), ("c", "E_c")):
        e, r = ts[f"E_{k}"], ts[f"dE_{k}"]
        run = np.concatenate([[0.0], np.cumsum(np.diff(e) - 0.5 * (r[1:] + r[:-1]) * w)])
        a1.plot(t, run, lw=1.0, label=f"{label}: change − ∫rate dt")
    d_int = np.concatenate([[0.0], np.cumsum(0.5 * (ts["D"][1:] + ts["D"][:-1]) * w)])
    a1.plot(t, 0.01 * d_int, "k:", lw=0.8, label="1% of ∫D dt")
    a1.set_xlabel("t (t_c)")
    a1.set_ylabel("energy (κ_b)")
    a1.legend(fontsize=8, loc="upper left")
    for ax in (a0, a1):
        for x in edges[1:-1]:
            ax.axvline(x, color="0.6", lw=0.6)
    a0.set_title(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)


def main(run: Path, edges_spec: str | None, json_path: Path | None,
         figure_path: Path | None) -> None:
    """``scripts/budget_whole.py``: the intervals of ``edges_spec`` (comma-separated times;
    default 0, t_b, t_s) up to the last row, printed, drawn and written where asked."""
    ts = analysis.read_timeseries(run)
    t_last = float(ts["t"][-1])
    if edges_spec:
        edges = sorted(float(s) for s in edges_spec.split(","))
    else:
        reg = analysis.regimes(ts)
        edges = [0.0] + [v for v in (reg["t_b"], reg["t_s_end"]) if v is not None]
    if edges[-1] < t_last:
        edges.append(t_last)
    rows = intervals(ts, edges)
    result = {"run": str(run), "t_last": t_last, "steps": int(ts["step"][-1]),
              "closure": analysis.budget_closure(ts), "max_D": float(np.abs(ts["D"]).max()),
              "t_max_residual": float(ts["t"][int(np.argmax(np.abs(ts["residual"])))]),
              "intervals": rows[:-1], "whole": rows[-1], "segments": segments(run)}
    report(result, rows)
    if figure_path:
        figure(ts, edges, figure_path, f"{run}: {result['steps']} steps to t = {t_last:.4g}")
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(result, indent=1) + "\n")


def report(result: dict, rows: list[dict]) -> None:
    """The closure, every interval's row and the remeshes and resumes, printed."""
    print(f"{result['run']}: {result['steps']} steps to t = {result['t_last']:.4g}; closure "
          f"{100 * result['closure']:.2f}% of max D {result['max_D']:.4g} "
          f"(at t = {result['t_max_residual']:.4g})")
    print("   t0 -     t1   rows    max D  max|res|/maxD  int|res|/intD   jump_b   jump_p"
          "   jump_c  unaccounted/intD (trapezoid; left rule)")
    for r in rows:
        print(f"{r['t0']:6.4f} - {r['t1']:6.4f} {r['rows']:6d} {r['max_D']:8.3g} "
              f"{100 * r['max_residual_over_run_max_D']:12.3f}% "
              f"{100 * r['int_abs_residual_over_int_D']:12.2f}% {r['jump_b']:+8.3f} "
              f"{r['jump_p']:+8.3f} {r['jump_c']:+8.3f} {100 * r['unaccounted_fraction']:+14.1f}%; "
              f"{r['jump_b_left']:+.3f} {r['jump_p_left']:+.3f} {r['jump_c_left']:+.3f} "
              f"{100 * r['unaccounted_fraction_left']:+.1f}%; E_c by differences: "
              f"{100 * r['max_residual_ec_by_differences_over_run_max_D']:.2f}% of max D, "
              f"median {100 * r['median_residual_ec_by_differences_over_step_D']:.1f}% of D")
    for s in result["segments"]:
        print(f"{s['kind']} at step {s['step']} (t = {s['t']:.4g})")
