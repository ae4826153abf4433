"""profile.csv (membrane_fem/profiling.py): one line per row, totals across a resume, the split
by regime."""

from __future__ import annotations

import json

import numpy as np

from membrane_fem import analysis, profiling
from membrane_fem import scene as sc
from membrane_fem.api import resume_run
from membrane_fem.simulation import Simulation


def _scene(t_end: float) -> dict:
    return sc.load({"gamma": 1.0, "mesh": {"vertices": 412}, "time": {"dt": 1e-3,
                    "t_end": t_end, "scheme": "bdf2"}, "output": {"every": 4},
                    "contact": {"enabled": True, "cutoff": 0.0}})


def test_profile_follows_the_rows_and_the_resume(tmp_path):
    out = tmp_path / "run"
    Simulation(_scene(0.008)).run(out, progress=False)
    resume_run(out, {"time.t_end": 0.016})
    prof = profiling.read(out)
    ts = analysis.read_timeseries(out)
    status = json.loads((out / "status.json").read_text())
    assert np.array_equal(prof["step"], ts["step"]) and np.array_equal(prof["t"], ts["t"])
    for key in ("wall", "solves", *profiling.PHASES):  # totals: never decrease, resume included
        assert np.all(np.diff(prof[key]) >= 0), key
    # the last row's totals precede its own step's update (row 16 is the end: no update)
    assert prof["solves"][-1] == status["solves"]
    assert prof["contact"][-1] > 0 and prof["factor"][-1] > 0 and prof["output"][-1] > 0
    phases = sum(prof[k][-1] for k in profiling.PHASES)
    assert phases <= prof["wall"][-1] * 1.01


def test_regimes_add_up_to_the_whole():
    t = np.linspace(0.0, 1.0, 11)
    prof = {k: t * 10.0 for k in profiling.COLUMNS}
    prof["t"] = t
    split = profiling.by_regime(prof, {"buckling": 0.35, "smoothing": 0.75, "folding": None})
    assert [e["steps"] for e in split.values()] == [3, 4, 3]
    assert sum(e["solves"] for e in split.values()) == prof["solves"][-1]
    assert split["smoothing"]["t0"] == t[3] and split["folding"]["t1"] == 1.0


def test_resume_reads_a_profile_with_fewer_columns(tmp_path):
    """A run folder whose profile.csv lacks a phase column resumes: the kept rows get 0
    there, the totals come from the checkpoint's row."""
    from mpi4py import MPI

    old = [c for c in profiling.COLUMNS if c != "estimate"]
    lines = [",".join(old)] + [",".join(str(float(i + 1)) for _ in old) for i in range(3)]
    (tmp_path / profiling.NAME).write_text("\n".join(lines) + "\n")
    prof = profiling.Profile(MPI.COMM_WORLD, tmp_path, rows=2)
    prof.finish(None, None)
    back = profiling.read(tmp_path)
    assert len(back["t"]) == 2 and np.all(back["estimate"] == 0.0)
    assert prof.totals["factor"] == 2.0 and prof.totals["estimate"] == 0.0
