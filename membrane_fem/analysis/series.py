"""Run-folder readers and the regime detectors on a run's time series: ``timeseries.csv``
(t_b, t_s, the power budget) and the frame files.

Definitions: :mod:`membrane_fem.analysis` and docs/analysis.md. Units: time in t_c, energies in
kappa_b, powers in kappa_b / t_c.
"""

from __future__ import annotations

import csv
import json
import tomllib
from pathlib import Path

import numpy as np


def read_timeseries(folder: str | Path) -> dict[str, np.ndarray]:
    """The columns of ``timeseries.csv`` in a run folder (or the CSV itself) as float arrays."""
    path = Path(folder)
    if path.is_dir():
        path = path / "timeseries.csv"
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no rows")
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def running_median(y: np.ndarray, window: int) -> np.ndarray:
    """Centred running median (the window shrinks at the ends)."""
    h = max(int(window) // 2, 0)
    return np.array([np.median(y[max(i - h, 0): i + h + 1]) for i in range(len(y))])


def buckling_time(ts: dict[str, np.ndarray]) -> float | None:
    """t_b: the first time a face is flagged for contact (None: no contact in the run)."""
    if "contact_flagged" not in ts:
        return None
    hit = np.flatnonzero(ts["contact_flagged"] > 0)
    return float(ts["t"][hit[0]]) if len(hit) else None


def smoothing_end(ts: dict[str, np.ndarray], *, fraction: float = 0.05,
                  window: int = 9) -> float | None:
    """t_s: from the E_b peak after t_b on, the first time after which the running-median
    bending power stays below ``fraction`` of its maximum after the peak (None: not reached)."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    tb = buckling_time(ts)
    if tb is None:
        return None
    t = ts["t"]
    after = t >= tb
    power = running_median(np.abs(ts["dE_b"]), window)
    start = np.flatnonzero(after)[0] + int(np.argmax(ts["E_b"][after]))
    top = power[start:].max()
    above = np.flatnonzero(power[start:] > fraction * top)
    if len(above) == 0:
        return float(t[start])
    last = start + above[-1]
    if last + window >= len(t):
        return None  # still above at the end of the run (or only just below)
    return float(t[last + 1])


def budget_closure(ts: dict[str, np.ndarray]) -> float:
    """max |D + dE_b + dE_p + dE_c - area_power| / max D over the run."""
    return float(np.abs(ts["residual"]).max() / np.abs(ts["D"]).max())


def budget_integral(ts: dict[str, np.ndarray], t0: float | None = None,
                    t1: float | None = None, *, rule: str = "trapezoid") -> dict[str, float]:
    """The power budget in integral form over the rows with t0 <= t <= t1 (default: all).

    The residual of :func:`budget_closure` checks the powers of each row at its own shape. This
    checks the energies themselves: for each of E_b, E_p, E_c the change between the first and
    the last row minus the trapezoidal integral of its rate (``jump_b``, ``jump_p``,
    ``jump_c``). A change that no power accounts for comes from what happens between the rows:
    the contact model changing (a pair crossing r_c, a face changing its subdivision level), a
    redistribution or remeshing pass, or the time error of the integral (O(dt^2) for a
    second-order scheme). ``unaccounted`` = dF + int D dt - int area_power dt, the energy the
    run gained beyond the dissipation (0 for an exact balance), and ``unaccounted_fraction``
    that over int D dt.

    ``rule``: how a rate column is integrated between rows. ``"trapezoid"`` (second order on a
    smooth run) or ``"left"`` (each row's powers over its own step, first order). They differ
    where a row's powers are those of a state the step did not reach smoothly: after a
    redistribution or remeshing pass that excites a stiff transient, the trapezoid spreads the
    transient's first power over the preceding (possibly long) step.
    """
    if rule not in ("trapezoid", "left"):
        raise ValueError(f"rule must be 'trapezoid' or 'left', got {rule!r}")
    t = ts["t"]
    sel = np.ones(len(t), dtype=bool)
    if t0 is not None:
        sel &= t >= t0 - 1e-12
    if t1 is not None:
        sel &= t <= t1 + 1e-12
    if sel.sum() < 2:
        raise ValueError(f"fewer than two rows in [{t0}, {t1}]")

    def integral(y: np.ndarray) -> float:
        y = y[sel]
        at = y[:-1] if rule == "left" else 0.5 * (y[1:] + y[:-1])
        return float(np.sum(at * np.diff(t[sel])))

    out: dict[str, float] = {"t0": float(t[sel][0]), "t1": float(t[sel][-1]),
                             "rows": int(sel.sum())}
    df = 0.0
    for k in ("b", "p", "c"):
        e = ts[f"E_{k}"][sel]
        change = float(e[-1] - e[0])
        df += change
        out[f"change_{k}"] = change
        out[f"jump_{k}"] = change - integral(ts[f"dE_{k}"])
    out["int_D"] = integral(ts["D"])
    out["int_area_power"] = integral(ts["area_power"])
    out["change_F"] = df
    out["unaccounted"] = df + out["int_D"] - out["int_area_power"]
    out["unaccounted_fraction"] = out["unaccounted"] / out["int_D"] if out["int_D"] else 0.0
    return out


def regimes(ts: dict[str, np.ndarray], **smoothing) -> dict[str, float | None]:
    """t_b, t_s and the smoothing duration t_s - t_b (None where not reached)."""
    tb = buckling_time(ts)
    ts_end = smoothing_end(ts, **smoothing)
    return {"t_b": tb, "t_s_end": ts_end,
            "smoothing_duration": None if tb is None or ts_end is None else ts_end - tb,
            "t_last": float(ts["t"][-1])}


def frame_files(folder: str | Path) -> list[Path]:
    """The snapshot files ``frames/NNNN.npz`` of a run folder, in order. Where the folder has a
    ``frames.csv``, only the frames it lists (a resume truncates it to its checkpoint; files
    beyond it are from the run's abandoned future)."""
    files = sorted((Path(folder) / "frames").glob("[0-9]*.npz"))
    listed = Path(folder) / "frames.csv"
    if listed.exists():
        with open(listed) as f:
            files = files[: max(sum(1 for _ in f) - 1, 0)]
    return files


def scene_time(folder: str | Path) -> dict:
    """The ``[time]`` table of a run's stored ``scene.toml``."""
    return tomllib.loads((Path(folder) / "scene.toml").read_text()).get("time", {})


def status_of(folder: str | Path) -> str:
    """The ``status`` of a run folder's ``status.json`` ("absent" without a readable one)."""
    try:
        return json.loads((Path(folder) / "status.json").read_text())["status"]
    except (OSError, ValueError, KeyError):
        return "absent"
