"""The instantaneous power budget at every frame (membrane_fem/budget.py): it closes to the
linear solver's round-off, with and without contact, and does not touch the trajectory."""

from __future__ import annotations

import csv

import pytest
from test_cli import _cli, _rows

ARGS = ["collapse", "--set", "mesh.vertices=412", "--set", "contact.cutoff=0",
        "--set", "time.t_end=0.045", "--set", "output.every=10", "--no-progress"]


def _budget(folder):
    with open(folder / "budget.csv") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


@pytest.mark.parametrize("implicit", [False, True])
def test_instant_budget_closes_at_every_frame_and_leaves_the_run(tmp_path, implicit):
    on, off = tmp_path / "on", tmp_path / "off"
    extra = ["--set", f"contact.implicit={str(implicit).lower()}"]
    r = _cli("run", *ARGS, *extra, "--set", "output.instant_budget=true", "--out", str(on))
    assert r.returncode == 0, r.stderr
    r = _cli("run", *ARGS, *extra, "--out", str(off))
    assert r.returncode == 0, r.stderr
    budget = _budget(on)
    frames = (on / "frames.csv").read_text().splitlines()[1:]
    assert [int(b["frame"]) for b in budget] == list(range(len(frames)))
    assert max(b["residual_over_D"] for b in budget) < 1e-10  # round-off, not O(dt)
    assert all(b["D"] > 0 for b in budget)
    assert _rows(on / "timeseries.csv") == _rows(off / "timeseries.csv")  # bit for bit
    # the step's own budget (linearly implicit, first order) is far from closed in contact
    rows = _rows(on / "timeseries.csv")
    assert max(abs(r["residual"]) / r["D"] for r in rows[1:]) > 1e-3
