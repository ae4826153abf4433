"""The time schemes (membrane_fem/schemes.py): bdf2's order, cost, budget, history and resume."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from test_cli import _rows
from test_mpi import _mpiexec

from membrane_fem import scene as sc
from membrane_fem.api import resume_run
from membrane_fem.linear import mode_scene
from membrane_fem.simulation import Simulation
from membrane_fem.spectral import fit_rate, growth_rate_theory

#: Gamma = 1, l = 4 (the dominant mode) on 412 vertices: (dt, steps, rows skipped by the fit)
STEPS = ((1.2e-3, 12, 2), (6e-4, 24, 4), (3e-4, 48, 8))


@pytest.fixture(scope="module")
def bdf2_modes():
    """The l = 4 growth at three steps with bdf2: (rows, solves) per step."""
    out = []
    for dt, n, _ in STEPS:
        sim = Simulation(mode_scene(4, 1.0, dt, 412, n, amplitude=1e-3, scheme="bdf2"))
        rows = sim.run(None, progress=False)
        out.append((rows, sim.solves))
    return out


def test_bdf2_takes_one_solve_per_step(bdf2_modes):
    """One solve per step after the extrapolated start step's three (steps 0..n, no limiter
    re-solves at these steps)."""
    for (rows, solves), (_, n, _) in zip(bdf2_modes, STEPS, strict=True):
        assert len(rows) == n + 1
        assert solves == 3 + n, (solves, n)


def test_bdf2_growth_rate_is_second_order_and_within_2_percent(bdf2_modes):
    """The rate at the paper's dt = 0.0012 within 2% of sigma_4 (measured -1.74%, of which
    about -0.9% is the 412-vertex mesh's), and its change with dt of second order (measured
    1.87; Euler's is ~0.9)."""
    theory = float(growth_rate_theory(4, 1.0))
    rates = []
    for (rows, _), (_, _, skip) in zip(bdf2_modes, STEPS, strict=True):
        t = np.array([r["t"] for r in rows])[skip:]
        a = np.array([r["mode_amplitude"] for r in rows])[skip:]
        rates.append(fit_rate(t, a))
    assert abs(rates[0] / theory - 1) < 0.02, rates
    order = np.log2((rates[0] - rates[1]) / (rates[1] - rates[2]))
    assert 1.8 < order < 2.3, (order, rates)


def test_bdf2_row_budget_closes_at_second_order(bdf2_modes):
    """The row of step n shows X^n with the velocity of the solve that produced it: its power
    residual, the tension's work int lambda div_G v on X^n included, is O(dt^2) (measured
    1.15e-2 and 3.0e-3 of D at dt = 1.2e-3 and 6e-4 at the last row, once the start's
    mesh-scale transient has decayed; 2.1e-3 and 5e-4 without the tension's work)."""
    res = [abs(rows[-1]["residual"]) / rows[-1]["D"] for rows, _ in bdf2_modes[:2]]
    assert res[0] < 0.02, res
    assert 3.0 < res[0] / res[1] < 5.0, res


def _growth(dt: float, t_end: float, **keys) -> dict:
    raw = {"gamma": 0.5, "mesh": {"vertices": 412},
           "initial": {"kind": "noise", "amplitude": 1e-3, "seed": 2},
           "time": {"dt": dt, "t_end": t_end, "scheme": "bdf2", **keys},
           "output": {"every": 4}, "contact": {"enabled": False}}
    return sc.load(raw)


def _compare(a: list[dict], b: list[dict], tol: float) -> None:
    assert [r["step"] for r in a] == [r["step"] for r in b]
    for key in ("t", "E_b", "D", "volume", "max_speed"):
        x, y = (np.array([r[key] for r in rows]) for rows in (a, b))
        assert np.abs(x - y).max() <= tol * np.abs(x).max(), key


@pytest.fixture(scope="module")
def whole():
    return Simulation(_growth(2e-3, 0.04)).run(None, progress=False)


def test_bdf2_resume_continues_the_history(tmp_path, whole):
    """A bdf2 run resumed from its last checkpoint (it carries w^n, v^n, the tension and
    dt_prev) takes the same steps as the uninterrupted run, to round-off."""
    first = Simulation(_growth(2e-3, 0.024)).run(tmp_path / "run", progress=False)
    assert len(first) == 13
    result = resume_run(tmp_path / "run", {"time.t_end": 0.04})
    assert result.rows[0]["step"] == 12  # the checkpoint's step, solved again
    _compare(first[-1:], result.rows[:1], 1e-12)
    _compare(whole, first + result.rows[1:], 1e-12)


@pytest.mark.skipif(_mpiexec() is None, reason="no mpiexec")
def test_bdf2_history_resumes_on_two_ranks(tmp_path, whole):
    """The history arrays are node fields in input numbering: a serial checkpoint resumed on
    two ranks continues the serial run (to 1e-8, the partition's round-off)."""
    Simulation(_growth(2e-3, 0.024)).run(tmp_path / "run", progress=False)
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    r = subprocess.run([_mpiexec(), "-n", "2", sys.executable, "-m", "membrane_fem.cli", "run",
                        "--resume", str(tmp_path / "run"), "--set", "time.t_end=0.04",
                        "--no-progress"], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    _compare(whole, _rows(tmp_path / "run" / "timeseries.csv"), 1e-8)


def test_bdf2_error_control_takes_fewer_solves_than_extrapolated():
    """With time.tolerance, bdf2's estimate (the energy defect of its solve) sets the steps
    like the extrapolated scheme's: accepted steps within the tolerance, at one solve each."""
    counts = {}
    for scheme in ("bdf2", "extrapolated"):
        sim = Simulation(_growth(2e-3, 0.06, scheme=scheme, tolerance=0.05))
        rows = sim.run(None, progress=False)
        errors = [r["step_error"] for r in rows[:-1] if np.isfinite(r["step_error"])]
        assert max(errors) <= 0.05
        counts[scheme] = (sim.solves, len(rows), rows[-1]["E_b"])
    (s_b, _, e_b), (s_e, _, e_e) = counts["bdf2"], counts["extrapolated"]
    assert s_b < 0.5 * s_e, counts
    assert e_b == pytest.approx(e_e, rel=1e-3), counts


def test_bdf2_step_rejected_twice_restarts():
    """Two rejections of one step drop the history (the step is retaken as a start step,
    counted); one rejection, or rejections of different steps, do not."""
    from membrane_fem.schemes import BDF2, History
    from membrane_fem.state import Counters

    counters = Counters()
    scheme = BDF2(counters)
    h = History(np.zeros(3), np.zeros(3), np.zeros(1), 1e-3)
    scheme.history = h
    scheme.rejected()
    assert scheme.history is h and counters.scheme_restarts == 0
    scheme.rejected()
    assert scheme.history is None and counters.scheme_restarts == 1
    scheme.history = h
    scheme.rejected()
    scheme._rejections = 0  # what accepted() does
    scheme.rejected()
    assert scheme.history is h and counters.scheme_restarts == 1
