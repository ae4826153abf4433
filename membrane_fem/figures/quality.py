"""Lagrangian against redistributed mesh: element quality and bending energy over one scene.

Reads two run folders (timeseries.csv) of the same scene, one with ``mesh.redistribute = false``
and one with ``true``, and draws the min element quality q(t) and E_b(t) of both; the summary
has the min quality of each run, the largest relative E_b difference before first contact (the
first step with a flagged contact face, or the whole common time window without contact), and
where the Lagrangian run first falls below the threshold 0.3.

The runs take different steps (the step limiter), so E_b of the redistributed run is linearly
interpolated to the Lagrangian run's times.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

THRESHOLD = 0.3


def _series(folder: Path) -> dict[str, np.ndarray]:
    """A run's timeseries.csv columns (refusing an empty one)."""
    with open(folder / "timeseries.csv") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{folder}: timeseries.csv has no rows")
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def summary(lag: dict, ale: dict) -> dict:
    """The comparison of the module docstring."""
    t_end = min(lag["t"][-1], ale["t"][-1])
    contact = [np.flatnonzero(s.get("contact_flagged", np.zeros(1)) > 0) for s in (lag, ale)]
    t_contact = min((s["t"][c[0]] for s, c in zip((lag, ale), contact, strict=True) if len(c)),
                    default=t_end)
    sel = lag["t"] <= min(t_contact, t_end)
    eb_ale = np.interp(lag["t"][sel], ale["t"], ale["E_b"])
    rel = np.abs(eb_ale / lag["E_b"][sel] - 1.0)
    below = np.flatnonzero(lag["min_quality"] < THRESHOLD)
    return {
        "t_common": float(t_end),
        "t_first_contact": float(t_contact),
        "max_rel_Eb_difference_before_contact": float(rel.max(initial=0.0)),
        "min_quality_lagrangian": float(lag["min_quality"].min()),
        "min_quality_redistributed": float(ale["min_quality"].min()),
        "final_quality_lagrangian": float(lag["min_quality"][-1]),
        "final_quality_redistributed": float(ale["min_quality"][-1]),
        "lagrangian_below_threshold_at_t": (float(lag["t"][below[0]]) if len(below) else None),
        "threshold": THRESHOLD,
        "max_area_drift_lagrangian": float(np.abs(lag["area_drift"]).max()),
        "max_area_drift_redistributed": float(np.abs(ale["area_drift"]).max()),
        "steps": [len(lag["t"]), len(ale["t"])],
    }


def plot(lag: dict, ale: dict, info: dict, path: Path, label: str) -> None:
    """Min quality and E_b of both runs against t."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    for s, name, style in ((lag, "Lagrangian", "-"), (ale, "redistributed", "--")):
        ax[0].plot(s["t"], s["min_quality"], style, label=name)
        ax[1].plot(s["t"], s["E_b"], style, label=name)
    ax[0].axhline(THRESHOLD, color="k", lw=0.8, ls=":")
    if info["t_first_contact"] < info["t_common"]:
        for a in ax:
            a.axvline(info["t_first_contact"], color="gray", lw=0.8, ls=":")
    ax[0].set(xlabel="t / t_c", ylabel="min element quality q", ylim=(0, 1), title=label)
    ax[1].set(xlabel="t / t_c", ylabel="E_b / κ_b",
              title=f"max |ΔE_b|/E_b before contact: "
                    f"{100 * info['max_rel_Eb_difference_before_contact']:.2f}%")
    for a in ax:
        a.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)


def main(lag_folder: Path, ale_folder: Path, out: Path, json_path: Path | None,
         label: str) -> None:
    """``scripts/quality_compare.py``: the figure, the summary printed and, with
    ``json_path``, written."""
    lag, ale = _series(lag_folder), _series(ale_folder)
    info = summary(lag, ale)
    plot(lag, ale, info, out, label)
    text = json.dumps(info, indent=2)
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(text + "\n")
    print(text)
