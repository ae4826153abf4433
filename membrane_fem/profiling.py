"""``profile.csv``: where a run's time goes, step by step (PETSc's ``-log_view`` per stage).

One line per row of ``timeseries.csv``, the run's totals up to that step: wall seconds of the
time loop, solves, rejected steps, factorisations, Krylov iterations, and the seconds of each
phase (assembly, factorisation, Krylov/back-substitution, contact, curvature, the error
estimate's energies, redistribution and output: the monitors' rows, frames, shape series and
checkpoints; the rest of the wall time is the rows' observables and the step's bookkeeping).
The totals run across resumes and remeshes; :func:`by_regime` splits them at t_b, t_s and t_f
(``./mf python scripts/profile_run.py RUN``).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from membrane_fem import analysis

NAME = "profile.csv"
#: The solver's phases (``MembraneSolver.timings`` keys) and the integrator's output time.
PHASES = ("assemble", "factor", "solve", "contact", "curvature", "estimate", "redistribute",
          "output")
COUNTS = ("solves", "steps_rejected", "factorisations", "iterations")
COLUMNS = ("step", "t", "wall", *COUNTS, *PHASES)


class Profile:
    """Writes ``profile.csv`` in a run folder (rank 0), appending after a resume (a monitor
    with the ``step_done``, ``rollback`` and ``finish`` hooks of
    :class:`membrane_fem.monitors.Monitor`)."""

    def __init__(self, comm, folder: Path, rows: int = 0) -> None:
        self.comm = comm
        self.path = Path(folder) / NAME
        self.totals = dict.fromkeys(COUNTS[2:] + PHASES, 0.0)
        self._seen: tuple[int, dict[str, float]] | None = None  # (solver id, its last values)
        self._out_seen: tuple[int, float] | None = None
        self._file = None
        if comm.rank != 0:
            return
        kept: list[dict[str, str]] = []
        if rows and self.path.exists():  # a resume: the rows up to the checkpoint's
            with open(self.path) as f:
                kept = list(csv.DictReader(f))[:rows]
        if kept:  # the totals so far (a column the file lacks: 0)
            self.totals = {k: float(kept[-1].get(k) or 0.0) for k in self.totals}
        with open(self.path, "w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(COLUMNS)
            w.writerows([[r.get(k) or "0.0" for k in COLUMNS] for r in kept])
        self._file = open(self.path, "a", newline="")
        self._writer = csv.writer(self._file, lineterminator="\n")

    def _accumulate(self, run) -> None:
        solver = run.model.solver
        now = {**{k: float(solver.timings.get(k, 0.0)) for k in PHASES[:-1]},
               "factorisations": float(solver.stats.get("factorisations", 0)),
               "iterations": float(solver.stats.get("iterations", 0))}
        last = self._seen[1] if self._seen and self._seen[0] == id(solver) else {}
        for k, v in now.items():
            self.totals[k] += v - last.get(k, 0.0)
        self._seen = (id(solver), now)
        out = run.output_seconds
        last_out = self._out_seen[1] if self._out_seen and self._out_seen[0] == id(run) else 0.0
        self.totals["output"] += out - last_out
        self._out_seen = (id(run), out)

    def step_done(self, run, row: dict[str, float]) -> None:
        self._accumulate(run)
        if run.state.replay or self._file is None:
            return
        c = run.state.counters
        values = [int(row["step"]), row["t"], run.wall(), c.solves, c.steps_rejected,
                  *(self.totals[k] for k in COUNTS[2:] + PHASES)]
        self._writer.writerow([repr(float(v)) if isinstance(v, float) else v for v in values])
        self._file.flush()

    def rollback(self, run, rows: int, frames: int) -> None:
        if self._file is None:
            return
        self._file.close()
        lines = self.path.read_text().splitlines()[: 1 + rows]
        self.path.write_text("".join(line + "\n" for line in lines))
        self._file = open(self.path, "a", newline="")
        self._writer = csv.writer(self._file, lineterminator="\n")

    def finish(self, run, outcome) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def read(folder: str | Path) -> dict[str, np.ndarray]:
    """``profile.csv`` of a run folder as columns."""
    with open(Path(folder) / NAME) as f:
        rows = list(csv.DictReader(f))
    # a column the file lacks reads as zeros
    return {k: np.array([float(r.get(k) or 0.0) for r in rows]) for k in COLUMNS}


def by_regime(profile: dict[str, np.ndarray], bounds: dict[str, float | None]
              ) -> dict[str, dict[str, Any]]:
    """The totals of ``profile`` over each interval between the times ``bounds`` (in order,
    e.g. {"buckling": t_b, "smoothing": t_s, "folding": t_f}: buckling is [0, t_b], ...);
    an interval whose end is None runs to the last row. Each interval: t0, t1, steps and the
    differences of every count and phase, and its seconds per phase as fractions of its wall."""
    t = profile["t"]
    out: dict[str, dict[str, Any]] = {}
    start = 0
    t0 = float(t[0])
    for name, t1 in bounds.items():
        end = len(t) - 1 if t1 is None else int(np.searchsorted(t, t1, side="right")) - 1
        end = max(end, start)
        entry: dict[str, Any] = {"t0": t0, "t1": float(t[end]), "steps": end - start}
        for k in ("wall", *COUNTS, *PHASES):
            entry[k] = float(profile[k][end] - profile[k][start])
        wall = entry["wall"]
        entry["other"] = wall - sum(entry[k] for k in PHASES)  # observables, bookkeeping
        entry["fractions"] = {k: entry[k] / wall if wall > 0 else 0.0
                              for k in (*PHASES, "other")}
        out[name] = entry
        start, t0 = end, float(t[end])
        if t1 is None:
            break
    return out


def report(folder: str | Path) -> dict[str, Any]:
    """The profile of a run folder split at its t_b, t_s and t_f (the first contact, the end of
    smoothing and the neck stop: :func:`membrane_fem.analysis.regimes`; t_f is the last row of
    a run stopped at the neck), with the whole run's totals."""
    folder = Path(folder)
    ts = analysis.read_timeseries(folder)
    status = json.loads((folder / "status.json").read_text())
    reg = analysis.regimes(ts)
    t_f = float(ts["t"][-1]) if status.get("stopped") == "stopped_at_neck" else None
    prof = read(folder)
    bounds = {"buckling": reg["t_b"], "smoothing": reg["t_s_end"], "folding": t_f}
    if reg["t_b"] is None:  # no contact: no regimes, the whole run only
        bounds = {}
    elif reg["t_s_end"] is None:
        bounds = {"buckling": reg["t_b"], "smoothing": None}
    return {"folder": str(folder), "t_b": reg["t_b"], "t_s": reg["t_s_end"], "t_f": t_f,
            "status": status.get("status"), "regimes": by_regime(prof, bounds),
            "whole": by_regime(prof, {"whole": None})["whole"]}
