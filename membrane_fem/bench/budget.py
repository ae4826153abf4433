"""Power-budget closure against the error tolerance: the Gamma = 1 collapse through first contact.

Each tolerance eps runs the collapse scene (error-controlled steps, ``time.scheme =
"extrapolated"``, so every row's powers are taken along the Richardson velocity and the residual
D + dE_b + dE_p + dE_c - area_power is O(dt^2)) to the end time and measures, over the whole
run,

    closure = max_t |residual| / max_t D          (the issue's criterion: below 1%)

and the median of |residual| / D. Over the finest tolerances it fits closure ~ eps^p
(p ~ 2 when the step is proportional to eps) and states the tolerance that the fit needs for 1%.

Contact is linearly implicit (``contact.implicit``): with the explicit penalty the 412-vertex run
chatters after first contact (the step grows to 5e-4 and the next row's contact power jumps to
~4e4), and those rows alone put the closure at 61% for eps = 0.1 (measured).

Fixed steps (``time.tolerance = 0`` and ``time.adaptive = false``: no move limiter either, every
step is the given dt) are compared with error control at equal accuracy: over the fixed runs it
fits closure ~ dt^q and, for each tolerance, gives the fixed dt with the same closure, the steps
that dt takes to the end time (and to a later time T: t/dt is exact for fixed steps, and a
longer run's closure can only be larger, so this is a lower bound), and the ratio to the
controller's steps.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from membrane_fem import analysis


def run(folder: Path, vertices: int, t_end: float, extra: list[str], *,
        tolerance: float | None = None, fixed_dt: float | None = None) -> None:
    """One collapse run: error-controlled with ``tolerance``, or at the fixed step ``fixed_dt``
    (no error control, no move limiter)."""
    status = folder / "status.json"
    if status.exists() and json.loads(status.read_text()).get("status") == "finished":
        return
    exe = Path(sys.executable).parent / "membrane-fem"
    cmd = [str(exe), "run", "collapse_reference", "--out", str(folder), "--overwrite",
           "--no-progress",
           "--set", f"mesh.vertices={vertices}", "--set", "contact.cutoff=0",
           "--set", "contact.implicit=true", "--set", "solver.linear=lagged",
           "--set", "time.scheme=extrapolated", "--set", f"time.t_end={t_end}",
           "--set", "output.every=20"]
    if fixed_dt is None:
        cmd += ["--set", f"time.tolerance={tolerance}"]
    else:
        cmd += ["--set", f"time.dt={fixed_dt}", "--set", "time.adaptive=false"]
    for s in extra:
        cmd += ["--set", s]
    print(" ".join(cmd), flush=True)
    r = subprocess.run(cmd, env=dict(os.environ, PYTHONWARNINGS="ignore"))
    if r.returncode:
        raise SystemExit(f"run failed ({folder})")


def measure(folder: Path) -> dict:
    """Closure, median, t_b, steps and the end state of one finished run."""
    ts = analysis.read_timeseries(folder)
    st = json.loads((folder / "status.json").read_text())
    res, D = np.abs(ts["residual"]), np.abs(ts["D"])
    k = int(np.argmax(res))
    return {"folder": str(folder), "steps": int(len(ts["t"]) - 1),
            "steps_rejected": st.get("steps_rejected"), "wall_seconds": st.get("wall_seconds"),
            "t_b": analysis.buckling_time(ts), "max_D": float(D.max()),
            "closure": float(res.max() / D.max()), "t_of_max_residual": float(ts["t"][k]),
            "dt_at_max_residual": float(ts["dt"][k]),
            "median_abs_residual_over_D": float(np.median(res / D)),
            "t_end": float(ts["t"][-1]), "E_b_end": float(ts["E_b"][-1])}


def tolerance_runs(tols: list[float], out: Path, vertices: int, t_end: float,
                   extra: list[str]) -> list[dict]:
    """Every tolerance's run (``out``/tol_<eps>) measured."""
    entries = []
    for eps in tols:
        folder = out / f"tol_{eps:g}"
        run(folder, vertices, t_end, extra, tolerance=eps)
        entries.append({"tolerance": eps, **measure(folder)})
        e = entries[-1]
        print(f"eps = {eps:g}: {e['steps']} steps, closure {100 * e['closure']:.2f}% "
              f"(at t = {e['t_of_max_residual']:.4g}, dt = {e['dt_at_max_residual']:.2g}), "
              f"median {100 * e['median_abs_residual_over_D']:.2f}%", flush=True)
    return entries


def fixed_runs(dts: list[float], out: Path, vertices: int, t_end: float,
               extra: list[str]) -> list[dict]:
    """Every fixed step's run (``out``/fixed_<dt>) measured."""
    fixed = []
    for dt in dts:
        folder = out / f"fixed_{dt:g}"
        run(folder, vertices, t_end, extra, fixed_dt=dt)
        fixed.append({"dt": dt, **measure(folder)})
        e = fixed[-1]
        print(f"fixed dt = {dt:g}: {e['steps']} steps, closure {100 * e['closure']:.2f}% "
              f"(at t = {e['t_of_max_residual']:.4g}), t_b {e['t_b']}", flush=True)
    return fixed


def equal_closure(entries: list[dict], fixed: list[dict], t_end: float,
                  steps_to: float | None) -> dict:
    """For each tolerance, the fixed dt of equal closure (the fit over the fixed runs), its
    steps and their ratio to the controller's."""
    q, cq = np.polyfit(np.log([e["dt"] for e in fixed]),
                       np.log([e["closure"] for e in fixed]), 1)
    t_to = steps_to or t_end
    ref = fixed[-1]  # the finest fixed run: the reference for t_b and E_b
    equal = []
    for e in entries:
        dt_eq = float(np.exp((np.log(e["closure"]) - cq) / q))
        equal.append({
            "tolerance": e["tolerance"], "closure": e["closure"], "fixed_dt": dt_eq,
            "fixed_steps": t_end / dt_eq, "controlled_steps": e["steps"],
            "ratio": t_end / dt_eq / e["steps"],
            "fixed_steps_to": t_to / dt_eq,
            "t_b_vs_finest_fixed": e["t_b"] / ref["t_b"] - 1.0 if e["t_b"] else None,
            "E_b_end_vs_finest_fixed": e["E_b_end"] / ref["E_b_end"] - 1.0})
        print(f"eps = {e['tolerance']:g}: closure {100 * e['closure']:.2f}% needs fixed "
              f"dt = {dt_eq:.3g}, {equal[-1]['fixed_steps']:.0f} steps against "
              f"{e['steps']} ({equal[-1]['ratio']:.2f}x)", flush=True)
    return {"fit_exponent": float(q), "steps_to": t_to, "runs": equal}


def figure(entries: list[dict], fixed: list[dict], vertices: int, t_end: float,
           path: Path) -> None:
    """|residual| / max D over time per tolerance; with fixed runs, closure against steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    if fixed:
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 3.6))
        for runs, key, lab, mk in ((entries, "tolerance", r"$\epsilon$", "o-"),
                                   (fixed, "dt", r"fixed $\Delta t$", "s--")):
            ax2.loglog([e["steps"] for e in runs], [e["closure"] for e in runs], mk,
                       label=f"{lab} = " + ", ".join(f"{e[key]:g}" for e in runs))
        ax2.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax2.axhline(0.01, color="k", lw=0.8, ls="--")
        ax2.set_xlabel(f"steps to t = {t_end:g}")
        ax2.set_ylabel(r"max |residual| / max $D$")
        ax2.set_title("error control against fixed steps (no move limiter)", fontsize=9)
        ax2.legend(fontsize=7)
    else:
        fig, ax = plt.subplots(figsize=(6, 3.6))
    for e in entries:
        ts = analysis.read_timeseries(Path(e["folder"]))
        ax.semilogy(ts["t"], np.abs(ts["residual"]) / e["max_D"], lw=1,
                    label=f"$\\epsilon$ = {e['tolerance']:g} ({e['steps']} steps)")
    ax.axhline(0.01, color="k", lw=0.8, ls="--")
    if entries[0]["t_b"]:
        ax.axvline(entries[0]["t_b"], color="0.6", lw=0.8)
    ax.set_xlabel(r"$t / t_c$")
    ax.set_ylabel(r"|residual| / max $D$")
    ax.set_title(f"Power budget, $\\Gamma$ = 1 collapse, {vertices} vertices", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)


def main(tolerances: list[float], vertices: int, t_end: float, fit: int, out: Path,
         extra: list[str], json_path: Path, figure_path: Path, fixed_dts: list[float],
         steps_to: float | None) -> int:
    """``scripts/bench_budget.py``: the runs (finished ones reused), the fits, the JSON and
    the figure."""
    tols = sorted(tolerances, reverse=True)
    entries = tolerance_runs(tols, out, vertices, t_end, extra)
    finest = entries[-fit:]
    result = {"scene": "collapse_reference", "gamma": 1.0, "vertices": vertices, "t_end": t_end,
              "extra": extra, "runs": entries}
    if len(finest) >= 2:
        p, c = np.polyfit(np.log([e["tolerance"] for e in finest]),
                          np.log([e["closure"] for e in finest]), 1)
        result["fit"] = {"over": [e["tolerance"] for e in finest], "exponent": float(p),
                         "tolerance_for_1_percent": float(np.exp((np.log(0.01) - c) / p))}
        print(f"closure ~ eps^{p:.2f}; 1% needs eps = "
              f"{result['fit']['tolerance_for_1_percent']:.3g}")
    fixed = fixed_runs(sorted(fixed_dts, reverse=True), out, vertices, t_end, extra)
    if fixed:
        result["fixed"] = fixed
    if len(fixed) >= 2:  # equal closure: the fixed dt that the fit over the fixed runs needs
        result["equal_closure"] = equal_closure(entries, fixed, t_end, steps_to)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(result, indent=2) + "\n")
    figure(entries, fixed, vertices, t_end, figure_path)
    print(json_path, figure_path)
    return 0
