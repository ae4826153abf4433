"""Regimes of a collapse run from its time series: buckling, smoothing, folding.

Definitions (docs/analysis.md):

- ``t_b`` (end of buckling): the first time a face is flagged for contact, i.e. two sheets come
  within ``contact.flag_distance`` of each other (``contact_flagged > 0``); the paper's "duration
  of membrane collapse prior to self-contact".
- ``t_s`` (end of smoothing): after the peak of E_b, the first time from which the bending power
  |dE_b/dt| (running median over ``window`` rows) stays below ``fraction`` of its largest value
  after t_b until the end of the run. Smoothing releases the stored bending energy in spikes; in
  folding E_b decays slowly. None if the run ends before that.
- the power budget's closure: max |residual| / max D over the run.

Units: time in t_c, energies in kappa_b, powers in kappa_b / t_c.
"""

from __future__ import annotations

import csv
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
    bending power stays below ``fraction`` of its post-contact maximum (None: not reached)."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    tb = buckling_time(ts)
    if tb is None:
        return None
    t = ts["t"]
    after = t >= tb
    power = running_median(np.abs(ts["dE_b"]), window)
    top = power[after].max()
    start = np.flatnonzero(after)[0] + int(np.argmax(ts["E_b"][after]))
    above = np.flatnonzero(power[start:] > fraction * top)
    if len(above) == 0:
        return float(t[start])
    last = start + above[-1]
    if last + 1 >= len(t):
        return None  # still above at the end of the run
    return float(t[last + 1])


def budget_closure(ts: dict[str, np.ndarray]) -> float:
    """max |D + dE_b + dE_p + dE_c - area_power| / max D over the run."""
    return float(np.abs(ts["residual"]).max() / np.abs(ts["D"]).max())


def regimes(ts: dict[str, np.ndarray], **smoothing) -> dict[str, float | None]:
    """t_b, t_s and the smoothing duration t_s - t_b (None where not reached)."""
    tb = buckling_time(ts)
    ts_end = smoothing_end(ts, **smoothing)
    return {"t_b": tb, "t_s_end": ts_end,
            "smoothing_duration": None if tb is None or ts_end is None else ts_end - tb,
            "t_last": float(ts["t"][-1])}
