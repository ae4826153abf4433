"""The instantaneous power budget at every frame (membrane_fem/budget.py): it closes to the
linear solver's round-off in contact, and the run's trajectory is its pin, bit for bit."""

from __future__ import annotations

import csv
import subprocess

from test_cli import _rows
from test_trajectories import compare
from trajectories import make_pins as pins


def _budget(folder):
    with open(folder / "budget.csv") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def test_instant_budget_closes_at_every_frame_and_leaves_the_run(tmp_path):
    """The implicit-contact collapse of tests/trajectories (412 vertices, in contact from
    t = 0.039) with the instantaneous budget on."""
    out = tmp_path / "on"
    (args,) = pins.CASES["collapse_implicit"]["runs"]
    cmd = pins.command([*args, "--set", "output.instant_budget=true"], out)
    r = subprocess.run(cmd, capture_output=True, text=True, env=pins.env(), timeout=600)
    assert r.returncode == 0, r.stderr
    assert not compare(pins.load("collapse_implicit"), pins.read_folder(out), 0.0)
    budget = _budget(out)
    frames = (out / "frames.csv").read_text().splitlines()[1:]
    assert [int(b["frame"]) for b in budget] == list(range(len(frames)))
    assert all(b["D"] > 0 for b in budget)
    assert max(b["residual_over_D"] for b in budget) < 1e-10  # round-off, not O(dt)
    # the step's own budget (linearly implicit, first order) is far from closed in contact
    rows = _rows(out / "timeseries.csv")
    assert max(abs(r["residual"]) / r["D"] for r in rows[1:]) > 1e-3
