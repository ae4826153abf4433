"""What tangential redistribution costs and buys: runs compared over one window.

For each run over the rows with t >= ``t0`` (all rows by default) to its
last row (t_f for a run stopped by ``time.stop_at_neck``), from ``timeseries.csv``,
``status.json`` and ``meta.json``:

- ``t_f``: the first frame with the neck at the mesh resolution after ``t0`` (or after
  first contact), as ``time.stop_at_neck`` finds it, and ``t_f_interpolated``, the crossing
  within that frame's interval (:func:`membrane_fem.analysis.folding_time`);
- ``steps``: accepted steps in the window (rows - 1); ``dt_median``;
- ``passes_kept``: rows whose pass moved the nodes (``redistribution_move`` > 0);
  ``passes_undone``: passes measured by the energy gate (``mesh.redistribute_energy``,
  ``redistribution_dE_b`` != 0) and undone (no move);
- ``remesh_or_resume_at``: the checkpoints the run went on from inside the window, after a
  remesh or a resume (``meta.json``);
- ``min_quality`` over the window and at its end;
- the budget: ``jump_b`` (E_b's change beyond the trapezoidal integral of its rate, where
  redistribution and remeshing passes show), split into ``jump_b_at_segments`` (the one row
  interval at each remesh or resume, where a remesh's stiff transient and its re-triangulation
  sit) and ``jump_b_elsewhere``; ``unaccounted_fraction`` (:func:`membrane_fem.analysis.
  budget_integral`), max |residual| over the window's max D, and int |residual| dt / int D dt.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from membrane_fem import analysis


def compare(folder: Path, t0: float | None) -> tuple[dict, dict[str, np.ndarray]]:
    """The summary of one run over the window, and its series for the figure."""
    ts = analysis.read_timeseries(folder)
    t = ts["t"]
    sel = np.ones(len(t), bool) if t0 is None else t >= t0 - 1e-12
    d, res, dt = ts["D"][sel], ts["residual"][sel], ts["dt"][sel]
    w = np.diff(t[sel])
    status = json.loads((folder / "status.json").read_text())
    # each remesh and each resume goes on from a checkpoint (meta.json records its step): the
    # new mesh's first row is that step's next one
    meta = json.loads((folder / "meta.json").read_text())
    begun = [(int(r["step"]), float(r["t"])) for r in meta.get("resumed", [])
             if t0 is None or float(r["t"]) >= t0 - 1e-12]
    moved = ts.get("redistribution_move")
    gate = ts.get("redistribution_dE_b")
    kept = int(np.sum(moved[sel] > 0)) if moved is not None else 0
    undone = (int(np.sum((gate[sel] != 0) & ~(moved[sel] > 0)))
              if gate is not None and moved is not None else 0)
    budget = analysis.budget_integral(ts, t0, None)
    # t_f as time.stop_at_neck finds it (a frame), and interpolated within the frame interval
    necks = analysis.neck_series(folder)
    after = t0 if t0 is not None else analysis.buckling_time(ts)
    t_f = analysis.folding_time(necks, after=after)
    t_f_interp = analysis.folding_time(necks, after=after, interpolate=True)
    # E_b's change beyond its rate's integral over the row interval from the checkpoint step to
    # the new mesh's first row (a remesh's re-triangulation and the start of its transient)
    steps, eb, rate = ts["step"][sel], ts["E_b"][sel], ts["dE_b"][sel]
    row_jump = np.diff(eb) - 0.5 * (rate[1:] + rate[:-1]) * w
    at_segments = [float(row_jump[k]) for s0, _ in begun
                   for k in np.flatnonzero(steps[:-1] == s0)]
    t_e, e_b = t[sel], ts["E_b"][sel]
    series = {"t": t_e, "step": steps - steps[0], "neck_t": necks["t"], "neck": necks["r_neck"],
              "h": necks["h"], "jump_b": (e_b - e_b[0]) - np.concatenate(
                  [[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * w)])}
    return {
        "folder": str(folder), "t0": float(t[sel][0]), "t_last": float(t[sel][-1]),
        "stopped_at_neck": bool(status.get("stopped_at_neck", False)),
        "t_f": t_f, "t_f_interpolated": t_f_interp,
        "status": status.get("status"),
        "steps": int(sel.sum()) - 1, "dt_median": float(np.median(dt)),
        "passes_kept": kept, "passes_undone": undone,
        "remesh_or_resume_at": [{"step": s0, "t": t_} for s0, t_ in begun],
        "min_quality": float(ts["min_quality"][sel].min()),
        "end_quality": float(ts["min_quality"][sel][-1]),
        "E_b_end": float(ts["E_b"][sel][-1]),
        "jump_b": budget["jump_b"], "jump_b_at_segments": at_segments,
        "jump_b_elsewhere": budget["jump_b"] - sum(at_segments),
        "change_b": budget["change_b"], "int_D": budget["int_D"],
        "unaccounted_fraction": budget["unaccounted_fraction"],
        "max_residual_over_max_D": float(np.abs(res).max() / np.abs(d).max()),
        "int_abs_residual_over_int_D": float(
            np.sum(0.5 * (np.abs(res[1:]) + np.abs(res[:-1])) * w)
            / np.sum(0.5 * (d[1:] + d[:-1]) * w)),
    }, series


COLUMNS = ("t_f", "t_f_interpolated", "steps", "dt_median", "passes_kept", "passes_undone",
           "min_quality", "jump_b", "jump_b_elsewhere", "unaccounted_fraction",
           "max_residual_over_max_D", "int_abs_residual_over_int_D")


def main(runs: dict[str, Path], t0: float | None, json_path: Path | None,
         figure_path: Path | None, command: str) -> None:
    """``scripts/bench_redistribution.py``: the runs ``{label: folder}`` compared, the table
    printed, and the JSON (with ``command``, the command line) and the figure where asked."""
    out: dict[str, dict] = {}
    series: dict[str, dict[str, np.ndarray]] = {}
    for label, folder in runs.items():
        out[label], series[label] = compare(folder, t0)
    print("run".ljust(24) + " ".join(c[:12].rjust(12) for c in COLUMNS))
    for label, r in out.items():
        print(label.ljust(24) + " ".join(
            (f"{r[c]:12.4g}" if isinstance(r[c], float) else f"{r[c]!s:>12}") for c in COLUMNS))
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps({"command": command, "runs": out}, indent=2) + "\n")
    if figure_path:
        figure(series, out, t0, figure_path)


def figure(series: dict[str, dict[str, np.ndarray]], out: dict[str, dict], t0: float | None,
           path: Path) -> None:
    """Per run: the neck radius (t_f dotted), the steps taken and E_b beyond its rate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    for label, s in series.items():
        keep = s["neck_t"] >= (t0 if t0 is not None else 0.0) - 1e-12
        line, = ax[0].plot(s["neck_t"][keep], s["neck"][keep], label=label)
        tf = out[label]["t_f_interpolated"]
        if tf is not None:
            ax[0].axvline(tf, color=line.get_color(), lw=0.6, ls=":")
        ax[1].semilogy(s["t"][1:], s["step"][1:], color=line.get_color(), label=label)
        ax[2].plot(s["t"], s["jump_b"], color=line.get_color(), label=label)
    h = np.nanmean(np.concatenate([s["h"] for s in series.values()]))
    ax[0].axhline(h, color="k", lw=0.6, ls="--", label=f"h̄ ≈ {h:.3f}")
    ax[0].set(xlabel="t", ylabel="neck radius (surface detector)",
              title="neck; dotted: t_f (interpolated)")
    ax[1].set(xlabel="t", ylabel="steps taken", title="cost")
    ax[2].set(xlabel="t", ylabel="E_b change − ∫Ė_b dt",
              title="energy not accounted for by E_b's rate")
    ax[0].legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)

