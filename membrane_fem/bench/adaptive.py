"""Error-controlled steps against fixed steps on the collapse scene (issue: adaptive time steps).

Each argument is a finished run folder (``./mf run collapse --out ...``). For every reference
the table gives steps, solves and wall time to the common end time, t_b, t_s (membrane_fem.
analysis), E_b at the end, and the largest relative E_b difference over the run (the adaptive
series interpolated onto the reference's times), against the adaptive run. The numbers come
from the runs' own ``timeseries.csv`` and ``status.json``; the JSON entry (a label) is added to
(or replaced in) the table file, so several meshes share one table. :func:`end_shapes` draws
the frame nearest to the common end time of every run side by side (whole shape and cut
half); :func:`series` draws E_b(t) and dt(t) of every run, with t_b marked; E_b of each run at
given times (``E_b_at``) can be added, e.g. in the linear regime, after the noise's relaxation.

:func:`equal_accuracy`: the references are fixed-step runs (``time.adaptive = false``), each
with its own ``time.dt`` (read from its ``scene.toml``). t_b and E_b at the common end are
extrapolated to dt -> 0 from v(dt) = v* + c dt^p: three-point Richardson over the three shortest
steps (observed p; :func:`membrane_fem.analysis.fits.richardson`, only when the differences
shrink and keep their sign), or with two runs the scheme's nominal order (2 for
``extrapolated``, 1 for ``euler``). Every run, the error-controlled one included, gets its
relative error against v*, and the fitted law gives the longest fixed step within a given
accuracy (default 2%) of v* for both quantities and its step count t_end / dt: the fixed step
of equal accuracy that the step ratio is taken against. A quantity whose fixed-step values do
not converge gets no v* (and says why).

:func:`tolerance_limit`: every run is error-controlled, each with its own ``time.tolerance``;
t_b and E_b at the common end are extrapolated to eps -> 0 the same way (Richardson over the
three smallest eps, or order 1 through two), JSON key ``LABEL_tolerance_limit``; so is t_f
(:func:`folding_time`) when every run was stopped at the neck.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from membrane_fem import analysis, pictures
from membrane_fem.analysis.fits import against_limit, longest_within
from membrane_fem.analysis.series import scene_time


def summary(folder: Path, t_end: float, at: tuple[float, ...] = ()) -> dict:
    """One run up to ``t_end``: its status, steps, t_b, t_s, E_b at the end and at ``at``."""
    ts = analysis.read_timeseries(folder)
    status = json.loads((folder / "status.json").read_text())
    keep = ts["t"] <= t_end * (1 + 1e-9)
    reg = analysis.regimes({k: v[keep] for k, v in ts.items()})
    return {"folder": str(folder), "status": status["status"], "t_last": float(ts["t"][-1]),
            "steps_to_t_end": int(np.count_nonzero(keep)) - 1,
            "steps_total": status.get("steps"), "solves_total": status.get("solves"),
            "steps_rejected": status.get("steps_rejected"),
            "wall_seconds_total": status.get("wall_seconds"),
            "t_b": reg["t_b"], "t_s": reg["t_s_end"],
            "E_b_end": float(np.interp(t_end, ts["t"], ts["E_b"])),
            "dt_min": float(ts["dt"][keep].min()), "dt_max": float(ts["dt"][keep].max()),
            "scheme": scene_time(folder).get("scheme", "euler"),
            "E_b_at": {f"{t:g}": float(np.interp(t, ts["t"], ts["E_b"])) for t in at
                       if t <= ts["t"][-1]},
            "t_f": folding_time(folder, reg["t_b"])}


def folding_time(folder: Path, t_b: float | None) -> float | None:
    """t_f of a run stopped at the neck (``time.stop_at_neck``; None otherwise): the neck
    detector of docs/analysis.md over the run's frames after first contact, the crossing
    interpolated within the last frame interval."""
    if not scene_time(folder).get("stop_at_neck", False) or t_b is None:
        return None
    return analysis.folding_time(analysis.neck_series(folder), after=t_b, interpolate=True)


def fixed_dt(folder: Path) -> float:
    """``time.dt`` of a fixed-step run (its ``scene.toml``); refuses an error-controlled one."""
    time = scene_time(folder)
    if time.get("tolerance", 0.0) or time.get("adaptive", True):
        raise SystemExit(f"{folder}: --converged needs fixed-step references "
                         "(time.adaptive = false, no time.tolerance)")
    meta = folder / "meta.json"
    resumes = json.loads(meta.read_text()).get("resumed", []) if meta.exists() else []
    if any("time.dt=" in r.get("command", "") for r in resumes):
        raise SystemExit(f"{folder}: its time.dt changed on a resume, so it has no one fixed step")
    return float(time["dt"])


def equal_accuracy(adaptive: Path, refs: list[Path], t_end: float, within: float) -> dict:
    """v* of t_b and E_b(end), every run's error against it and the fixed step of equal
    accuracy (the references are fixed-step runs)."""
    runs = sorted(((fixed_dt(r), summary(r, t_end)) for r in refs), key=lambda x: -x[0])
    dts = [d for d, _ in runs]
    a = summary(adaptive, t_end)
    order = 2.0 if runs[-1][1]["scheme"] == "extrapolated" else 1.0
    out: dict = {"t_end": t_end, "within": within, "fixed_dts": dts, "quantities": {}}
    need = []
    for key in ("t_b", "E_b_end"):
        values = [s[key] for _, s in runs]
        conv = against_limit(dts, values, order)
        if "rel_err" in conv:
            conv["fixed_rel_err"] = conv.pop("rel_err")
        q: dict = {"fixed": values, "adaptive": a[key], **conv}
        if "value" in conv:
            q["adaptive_rel_err"] = (None if a[key] is None else a[key] / conv["value"] - 1.0)
            q["dt_within"] = longest_within(dts, values, conv, within)
            need.append(q["dt_within"])
        out["quantities"][key] = q
    out["adaptive_steps"] = a["steps_to_t_end"]
    out["fixed_steps"] = [s["steps_to_t_end"] for _, s in runs]
    if len(need) == 2:
        out["dt_within_both"] = min(need)
        out["fixed_steps_within"] = t_end / min(need)
        out["step_ratio_equal_accuracy"] = out["fixed_steps_within"] / max(a["steps_to_t_end"], 1)
    return out


def tolerance_limit(runs: list[Path], t_end: float) -> dict:
    """t_b and E_b(end) of error-controlled runs extrapolated to eps -> 0 (``time.tolerance``;
    the estimate is O(dt), so the nominal order is 1), and every run's relative error against
    that limit."""
    eps = []
    for r in runs:
        tol = scene_time(r).get("tolerance", 0.0)
        if not tol:
            raise SystemExit(f"{r}: --over-tolerance needs error-controlled runs (time.tolerance)")
        eps.append(float(tol))
    if len(set(eps)) != len(eps):
        raise SystemExit(f"--over-tolerance needs one run per tolerance, got {sorted(eps)}")
    rows = sorted(((e, summary(r, t_end)) for e, r in zip(eps, runs, strict=True)),
                  key=lambda x: -x[0])
    out: dict = {"t_end": t_end, "tolerances": [e for e, _ in rows],
                 "steps": [s["steps_to_t_end"] for _, s in rows],
                 "folders": [s["folder"] for _, s in rows], "quantities": {}}
    for key in ("t_b", "E_b_end", "t_f"):
        values = [s[key] for _, s in rows]
        if key == "t_f" and any(v is None for v in values):
            continue  # not every run was stopped at the neck
        out["quantities"][key] = {"values": values, **against_limit(out["tolerances"], values, 1.0)}
        if key == "t_f":
            out["solves"] = [s["solves_total"] for _, s in rows]
            out["wall_seconds"] = [s["wall_seconds_total"] for _, s in rows]
    return out


def compare(adaptive: Path, ref: Path, at: tuple[float, ...]) -> dict:
    """The adaptive run against one reference up to their common end time (printed)."""
    ad_ts, ref_ts = analysis.read_timeseries(adaptive), analysis.read_timeseries(ref)
    t_end = min(float(ad_ts["t"][-1]), float(ref_ts["t"][-1]))
    a, r = summary(adaptive, t_end, at), summary(ref, t_end, at)
    keep = ref_ts["t"] <= t_end
    eb = np.interp(ref_ts["t"][keep], ad_ts["t"], ad_ts["E_b"])
    rel = np.abs(eb / ref_ts["E_b"][keep] - 1.0)
    entry = {"t_end": t_end, "adaptive": a, "reference": r,
             "step_ratio": r["steps_to_t_end"] / max(a["steps_to_t_end"], 1),
             "t_b_rel_diff": (None if a["t_b"] is None or r["t_b"] is None
                              else a["t_b"] / r["t_b"] - 1.0),
             "t_s_rel_diff": (None if a["t_s"] is None or r["t_s"] is None
                              else a["t_s"] / r["t_s"] - 1.0),
             "E_b_end_rel_diff": a["E_b_end"] / r["E_b_end"] - 1.0,
             "E_b_max_rel_diff": float(rel.max()),
             "t_f_rel_diff": (None if a["t_f"] is None or r["t_f"] is None
                              else a["t_f"] / r["t_f"] - 1.0)}
    print(f"{ref}: t_end {t_end:.4g}, steps {r['steps_to_t_end']} -> "
          f"{a['steps_to_t_end']} ({entry['step_ratio']:.2f}x), t_b {r['t_b']} vs "
          f"{a['t_b']}, t_s {r['t_s']} vs {a['t_s']}, E_b(end) {r['E_b_end']:.4g} vs "
          f"{a['E_b_end']:.4g} ({100 * entry['E_b_end_rel_diff']:+.2f}%), max E_b diff "
          f"{100 * entry['E_b_max_rel_diff']:.2f}%"
          + ("" if entry["t_f_rel_diff"] is None else
             f", t_f {r['t_f']:.5g} vs {a['t_f']:.5g} ({100 * entry['t_f_rel_diff']:+.2f}%)"))
    return entry


def report_equal_accuracy(eq: dict, within: float, t_end: float) -> None:
    """:func:`equal_accuracy`'s limits, errors and fixed step of equal accuracy, printed."""
    for key, q in eq["quantities"].items():
        if "value" not in q:
            print(f"{key}: no dt -> 0 value: {q['why']}")
            continue
        errs = ", ".join(f"{d:.3g}: {100 * e:+.2f}%"
                         for d, e in zip(eq["fixed_dts"], q["fixed_rel_err"], strict=True))
        ad = q["adaptive_rel_err"]
        print(f"{key}: dt -> 0 {q['value']:.5g} (order {q['order']:.2f}, {q['from']}); "
              f"fixed {errs}; adaptive "
              f"{'-' if ad is None else f'{100 * ad:+.2f}%'}; within "
              f"{100 * within:g}% from dt <= {q['dt_within']:.3g}")
    if "fixed_steps_within" in eq:
        print(f"fixed step of equal accuracy {eq['dt_within_both']:.3g}: "
              f"{eq['fixed_steps_within']:.0f} steps to t = {t_end:.4g} against "
              f"{eq['adaptive_steps']} error-controlled "
              f"({eq['step_ratio_equal_accuracy']:.2f}x)")


def report_tolerance_limit(lim: dict) -> None:
    """:func:`tolerance_limit`'s limits and every run's error, printed."""
    for key, q in lim["quantities"].items():
        if "value" not in q:
            print(f"{key}: no eps -> 0 value: {q['why']}")
            continue
        errs = ", ".join(f"{e:g} ({n} steps): {100 * r:+.2f}%" for e, n, r
                         in zip(lim["tolerances"], lim["steps"], q["rel_err"], strict=True))
        print(f"{key}: eps -> 0 {q['value']:.5g} (order {q['order']:.2f}, {q['from']}); "
              f"{errs}")


def main(adaptive: Path, references: list[Path], *, json_path: Path, label: str | None,
         figure_path: Path | None, series_path: Path | None, at: list[float],
         converged: bool, within: float, over_tolerance: bool) -> int:
    """``scripts/bench_adaptive.py``: every reference compared, the limits asked for, the
    table entries written into ``json_path`` and the figures drawn."""
    entries = [compare(adaptive, ref, tuple(at)) for ref in references]
    table = json.loads(json_path.read_text()) if json_path.exists() else {}
    name = label or adaptive.name
    table[name] = entries
    t_end = min(e["t_end"] for e in entries)  # common to every run
    if converged:
        eq = equal_accuracy(adaptive, references, t_end, within)
        table[name + "_equal_accuracy"] = eq
        report_equal_accuracy(eq, within, t_end)
    if over_tolerance:
        lim = tolerance_limit([adaptive, *references], t_end)
        table[name + "_tolerance_limit"] = lim
        report_tolerance_limit(lim)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(table, indent=2) + "\n")
    if figure_path:
        end_shapes([adaptive, *references], t_end, figure_path)
    if series_path:
        series([adaptive, *references], series_path)
    return 0


def series(runs: list[Path], figure: Path) -> None:
    """E_b(t) and dt(t) of each run (t_b marked), labelled with its steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_e, ax_d) = plt.subplots(1, 2, figsize=(10, 3.6))
    for run in runs:
        ts = analysis.read_timeseries(run)
        (line,) = ax_e.plot(ts["t"], ts["E_b"], lw=1,
                            label=f"{run.name} ({len(ts['t']) - 1} steps)")
        ax_d.semilogy(ts["t"], ts["dt"], lw=1, color=line.get_color())
        tb = analysis.buckling_time(ts)
        if tb is not None:
            ax_e.plot([tb], [np.interp(tb, ts["t"], ts["E_b"])], "o", ms=4,
                      color=line.get_color())
    ax_e.set(xlabel=r"$t$ [$t_c$]", ylabel=r"$E_b$ [$\kappa_b$] (dots: $t_b$)")
    ax_d.set(xlabel=r"$t$ [$t_c$]", ylabel=r"$\Delta t$ [$t_c$]")
    ax_e.legend(fontsize=7)
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=150)


def end_shapes(runs: list[Path], t_end: float, figure: Path) -> None:
    """The frame nearest to ``t_end`` of each run, side by side, titled with its steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    fig, axes = plt.subplots(1, len(runs), figsize=(3.4 * len(runs), 2.2), squeeze=False)
    for ax, run in zip(axes[0], runs, strict=True):
        frames = [pictures.load_frame(f) for f in pictures.frame_files(run)]
        k = int(np.argmin([abs(f["t"] - t_end) for f in frames]))
        png = run / "pictures" / f"end_{k:04d}.png"
        png.parent.mkdir(exist_ok=True)
        pictures.snapshot(frames[k], png, label=f"t = {frames[k]['t']:.3g}")
        ts = analysis.read_timeseries(run)
        keep = ts["t"] <= t_end * (1 + 1e-9)
        ax.imshow(Image.open(png))
        ax.set_axis_off()
        ax.set_title(f"{run.name}: {np.count_nonzero(keep) - 1} steps, "
                     f"$E_b$ = {np.interp(t_end, ts['t'], ts['E_b']):.1f}", fontsize=8)
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=150)
