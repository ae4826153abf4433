"""Overview figure of a run folder (``membrane-fem plot RUN_DIR [--out PNG]``).

Stacked panels against t, from ``timeseries.csv``:

1. energies: E_b on its own axis, then the changes E_b - E_b(0), E_p - E_p(0), E_c - E_c(0)
   (with contact) and that of the total E = E_b + E_p + E_c;
2. powers: D, -dE_b/dt, -dE_p/dt, -dE_c/dt (with contact), area_power; the balance reads
   D = -dE_b - dE_p - dE_c + area_power;
3. the power budget's residual |residual| (left axis) and |residual| / max D over the run (the
   same curve on the right axis: analysis.budget_closure's normalisation), log scale;
4. the step dt actually taken, log scale.

Regimes (membrane_fem.analysis, docs/analysis.md) are shaded only where the data has them: a
run with Gamma > 0 (``gamma`` of ``scene.toml``) whose time series has a first contact t_b
(``contact_flagged > 0``) gets "buckling" (from the end of the initial transient to t_b), then
"smoothing" (t_b to t_s, or to the end of the run if t_s is not reached) and "folding" (t_s to
the end) if t_s is found. A Gamma = 0 run, or one without contact, gets no regime label.

The initial transient (:func:`transient_end`): the fast relaxation of the initial noise's high
degrees, where D falls by orders of magnitude over the first steps. It ends at the row of least
D before t_b (over the whole run without contact), and always includes row 0 (the initial
shape's powers). The power axis is scaled to the rows after it.

Units: time in t_c, energies in kappa_b, powers in kappa_b / t_c. Drawn on matplotlib's Agg
canvas (a ``Figure`` without pyplot): no PETSc, MPI or display needed.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from membrane_fem import analysis

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Columns the figure needs (the others it draws when present).
REQUIRED = ("t", "dt", "E_b", "E_p", "D", "dE_b", "dE_p", "residual")
#: Shading colour of each regime.
REGIME_COLOURS = {"buckling": "C0", "smoothing": "C1", "folding": "C2"}


class PlotError(ValueError):
    """The folder is not a readable run folder (no or empty ``timeseries.csv``, columns
    missing)."""


def read_gamma(folder: Path) -> float | None:
    """Gamma of the run (``gamma`` in ``folder/scene.toml``; None: no scene file, or no key)."""
    path = Path(folder) / "scene.toml"
    if not path.is_file():
        return None
    try:
        gamma = tomllib.loads(path.read_text()).get("gamma")
    except tomllib.TOMLDecodeError as e:
        raise PlotError(f"{path}: {e}") from e
    return None if gamma is None else float(gamma)


def read_run(folder: Path) -> dict[str, np.ndarray]:
    """The time series of a run folder, checked for the columns the figure needs."""
    folder = Path(folder)
    path = folder / "timeseries.csv"
    if not folder.is_dir():
        raise PlotError(f"{folder}: no such folder")
    if not path.is_file():
        raise PlotError(f"{folder}: no timeseries.csv (not a run folder, or the run has not "
                        "written a step yet)")
    try:
        ts = analysis.read_timeseries(path)
    except (ValueError, TypeError) as e:  # no rows, or a row that is not numbers
        raise PlotError(f"{path}: cannot read: {e}") from e
    missing = [k for k in REQUIRED if k not in ts]
    if missing:
        raise PlotError(f"{path}: missing column(s) {', '.join(missing)}")
    return ts


def has_contact(ts: dict[str, np.ndarray]) -> bool:
    """Whether the run has a contact model (an E_c or contact column that is not all zero)."""
    if "contact_flagged" in ts:
        return True
    return any(k in ts and bool(np.any(ts[k] != 0)) for k in ("E_c", "dE_c"))


def transient_end(ts: dict[str, np.ndarray], *, t_b: float | None = None) -> int | None:
    """Index of the first row after the initial transient: the row of least D among the rows
    before first contact ``t_b`` (all rows if None), and at least 1 (row 0, the initial shape's
    powers, is always transient). None if that is the last row: D falls throughout (e.g. a
    Gamma = 0 relaxation, all of it transient), so there is no "after"."""
    t, d = ts["t"], np.abs(ts["D"])
    before = np.flatnonzero(t < t_b) if t_b is not None else np.arange(len(t))
    if len(before) == 0:
        before = np.arange(len(t))
    i = max(int(before[np.nanargmin(d[before])]), 1)
    return i if i < len(t) - 1 else None


def closure_after_transient(ts: dict[str, np.ndarray]) -> float | None:
    """max |residual| / max D over the rows after the initial transient (:func:`transient_end`
    with t_b the run's first contact); None if there are no such rows."""
    i0 = transient_end(ts, t_b=analysis.buckling_time(ts))
    if i0 is None:
        return None
    return float(np.nanmax(np.abs(ts["residual"][i0:])) / np.nanmax(np.abs(ts["D"][i0:])))


def regime_spans(ts: dict[str, np.ndarray], *, gamma: float | None,
                 **smoothing) -> list[tuple[str, float, float]]:
    """The regimes the run has, as (name, t_start, t_end): buckling from the end of the initial
    transient to t_b, smoothing from t_b to t_s (the end of the run if t_s is not reached),
    folding from t_s to the end. Empty for Gamma = 0 or unknown, or a run without first
    contact (no t_b: buckling's end is not in the data). ``smoothing``: passed to
    :func:`membrane_fem.analysis.smoothing_end`."""
    if gamma is None or not gamma > 0:
        return []
    reg = analysis.regimes(ts, **smoothing)
    t_b, t_s, t_last = reg["t_b"], reg["t_s_end"], reg["t_last"]
    if t_b is None:
        return []
    spans = []
    i0 = transient_end(ts, t_b=t_b)
    t0 = float(ts["t"][i0]) if i0 is not None else float(ts["t"][0])
    if t0 < t_b:
        spans.append(("buckling", t0, t_b))
    end = t_s if t_s is not None else t_last
    if end > t_b:
        spans.append(("smoothing", t_b, end))
    if t_s is not None and t_last > t_s:
        spans.append(("folding", t_s, t_last))
    return spans


def _positive(y: np.ndarray) -> np.ndarray:
    """y with non-positive entries as NaN (left out on a log axis)."""
    return np.where(y > 0, y, np.nan)


def _limits(ax, ys: list[np.ndarray], sel: np.ndarray, *, margin: float = 0.08) -> None:
    """Scale ax's y axis to the rows ``sel`` of the curves ``ys`` (finite values only)."""
    vals = np.concatenate([y[sel] for y in ys]) if ys else np.array([])
    vals = vals[np.isfinite(vals)]
    if len(vals) == 0:
        return
    lo, hi = float(vals.min()), float(vals.max())
    pad = margin * (hi - lo) if hi > lo else max(abs(hi), 1.0) * margin
    ax.set_ylim(lo - pad, hi + pad)


def _energy_panels(ax_e, ax_d, ts: dict[str, np.ndarray], contact: bool) -> None:
    """E_b on its own axis, then the changes from t = 0 (E_p is defined up to a constant,
    -[p] V)."""
    t, e_c = ts["t"], ts.get("E_c", np.zeros_like(ts["t"]))
    ax_e.plot(t, ts["E_b"], color="C0", lw=1.4)
    ax_e.set_ylabel(r"$E_b$ / $\kappa_b$")
    total = ts["E_b"] + ts["E_p"] + e_c
    changes = [(r"$E_b - E_b(0)$", ts["E_b"] - ts["E_b"][0], "C0"),
               (r"$E_p - E_p(0)$", ts["E_p"] - ts["E_p"][0], "C2")]
    if contact:
        changes.append((r"$E_c - E_c(0)$", e_c - e_c[0], "C3"))
    changes.append((r"$E - E(0)$", total - total[0], "k"))
    for label, y, colour in changes:
        ax_d.plot(t, y, color=colour, lw=1.1, label=label)
    ax_d.axhline(0.0, color="0.7", lw=0.5)
    ax_d.set_ylabel(r"$E - E(0)$ / $\kappa_b$")
    ax_d.legend(fontsize=7, loc="best", ncol=2)


def _power_panel(ax_p, ts: dict[str, np.ndarray], contact: bool, after: np.ndarray) -> None:
    """The powers, scaled to the rows after the initial transient (D ~ 1e5 at t = 0)."""
    t = ts["t"]
    powers = [("D", ts["D"], "C0"), (r"$-\dot E_b$", -ts["dE_b"], "C1"),
              (r"$-\dot E_p$", -ts["dE_p"], "C2")]
    if contact:
        powers.append((r"$-\dot E_c$", -ts.get("dE_c", np.zeros_like(t)), "C3"))
    if ts.get("area_power") is not None:
        powers.append(("area power", ts["area_power"], "C5"))
    for label, y, colour in powers:
        ax_p.plot(t, y, color=colour, lw=1.1, label=label)
    ax_p.axhline(0.0, color="0.7", lw=0.5)
    _limits(ax_p, [y for _, y, _ in powers], after)
    ax_p.set_ylabel(r"power / ($\kappa_b / t_c$)")
    ax_p.legend(fontsize=7, loc="best", ncol=2)


def _residual_panel(ax_r, ts: dict[str, np.ndarray], i0: int | None) -> None:
    """|residual| on a log axis, with max D as a second scale."""
    t, res = ts["t"], np.abs(ts["residual"])
    dmax = float(np.nanmax(np.abs(ts["D"])))
    ax_r.plot(t, _positive(res), color="C4", lw=1.1)
    ax_r.set_yscale("log")
    ax_r.set_ylabel(r"|residual| / ($\kappa_b / t_c$)")
    if dmax > 0:
        sec = ax_r.secondary_yaxis("right", functions=(lambda y: y / dmax, lambda r: r * dmax))
        sec.set_ylabel(r"|residual| / max $D$")
        head = f"max |residual| / max D = {float(np.nanmax(res)) / dmax:.3g}"
        late = closure_after_transient(ts)
        if late is not None:
            head += f"; after the initial transient (t >= {t[i0]:.3g}): {late:.3g}"
        ax_r.set_title(head, fontsize=9)


def figure(ts: dict[str, np.ndarray], *, gamma: float | None = None,
           title: str = "") -> tuple[Figure, list[str]]:
    """The overview figure of a time series; returns (figure, the regime labels drawn)."""
    from matplotlib.figure import Figure  # no pyplot: Agg canvas, no global state
    from matplotlib.patches import Patch

    t = ts["t"]
    contact = has_contact(ts)
    spans = regime_spans(ts, gamma=gamma)
    i0 = transient_end(ts, t_b=analysis.buckling_time(ts))
    after = np.arange(len(t)) >= (i0 if i0 is not None else 0)

    fig = Figure(figsize=(7.5, 12.5))
    axes = fig.subplots(5, 1, sharex=True, height_ratios=[0.8, 1, 1, 1, 0.7])
    ax_e, ax_d, ax_p, ax_r, ax_dt = axes
    _energy_panels(ax_e, ax_d, ts, contact)
    _power_panel(ax_p, ts, contact, after)
    _residual_panel(ax_r, ts, i0)
    # the step taken (row 0 has dt = 0)
    ax_dt.plot(t, _positive(ts["dt"]), color="C7", lw=1.1, marker=".", ms=2)
    ax_dt.set_yscale("log")
    ax_dt.set_ylabel(r"$\Delta t$ / $t_c$")
    ax_dt.set_xlabel(r"$t$ / $t_c$")

    labels, patches = [], []
    for name, a, b in spans:
        for ax in axes:
            ax.axvspan(a, b, color=REGIME_COLOURS[name], alpha=0.1, lw=0)
        patches.append(Patch(color=REGIME_COLOURS[name], alpha=0.25,
                             label=f"{name} ({a:.4g} - {b:.4g})"))
        labels.append(name)
    head = title + ("" if gamma is None else f"  ($\\Gamma$ = {gamma:g})")
    fig.suptitle(head.strip(), fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.975 if patches else 1))
    if patches:  # one row under the title, with each regime's interval in t
        ax_e.legend(handles=patches, fontsize=7, loc="lower center", ncol=len(patches),
                    bbox_to_anchor=(0.5, 1.0), frameon=False)
    return fig, labels


def plot_run(folder: Path, out: Path | None = None) -> Path:
    """Draw the overview figure of the run in ``folder`` to ``out`` (default
    ``folder/plot.png``; parent folders are created) and return its path. Raises
    :class:`PlotError` if the folder has no readable ``timeseries.csv``."""
    folder = Path(folder)
    ts = read_run(folder)
    gamma = read_gamma(folder)
    out = Path(out) if out is not None else folder / "plot.png"
    fig, _ = figure(ts, gamma=gamma, title=folder.resolve().name)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    return out
