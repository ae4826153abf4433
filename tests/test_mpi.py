"""`mpirun -n 2` reproduces the serial time series (results independent of the partition)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_cli import _rows

ARGS = ["run", "growth", "--set", "mesh.vertices=412", "--set", "time.dt=0.001",
        "--set", "time.t_end=0.008", "--set", "analysis.spectrum_lmax=4",
        "--set", "contact.enabled=true", "--set", "contact.cutoff=0",
        "--set", "mesh.redistribute=true", "--no-progress"]


def _mpiexec() -> str | None:
    here = Path(sys.executable).parent / "mpiexec"
    return str(here) if here.exists() else shutil.which("mpiexec")


# error-controlled steps: the accept/reject decisions come from allreduced energies, so the
# ranks take the same steps as serial
CONTROLLED = ["--set", "time.scheme=extrapolated", "--set", "time.tolerance=0.1"]


@pytest.mark.skipif(_mpiexec() is None, reason="no mpiexec next to the interpreter or on PATH")
# With error control the steps lie on a geometric grid (Simulation.on_grid), so both runs take
# the same steps and agree like the fixed-step runs
@pytest.mark.parametrize("extra,nrows,rtol",
                         [(["--set", "time.scheme=euler"], 9, 1e-8), ([], 9, 1e-8),
                          (["--set", "time.scheme=euler", "--set", "solver.linear=iterative"], 9,
                           1e-8),
                          (["--set", "osmotic.reduced_volume=0.8",
                            "--set", "membrane.permeability=0.3"], 9, 1e-8),
                          pytest.param(CONTROLLED, None, 1e-8, marks=pytest.mark.slow)],
                         ids=["euler", "bdf2", "iterative", "solute_permeation",
                              "error_controlled"])
def test_two_ranks_match_serial(tmp_path, extra, nrows, rtol):
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    cmd = [sys.executable, "-m", "membrane_fem.cli", *ARGS, *extra]
    r1 = subprocess.run(cmd + ["--out", str(tmp_path / "s")], capture_output=True, text=True,
                        env=env, timeout=600)
    assert r1.returncode == 0, r1.stderr
    r2 = subprocess.run([_mpiexec(), "-n", "2", *cmd, "--out", str(tmp_path / "p")],
                        capture_output=True, text=True, env=env, timeout=600)
    assert r2.returncode == 0, r2.stderr
    assert "2 rank(s)" in r2.stderr
    a, b = _rows(tmp_path / "s" / "timeseries.csv"), _rows(tmp_path / "p" / "timeseries.csv")
    assert len(a) == len(b) == (nrows or len(a))
    for key in a[0]:
        # step_error is NaN on the last row (no step is taken from it)
        x = np.nan_to_num(np.array([r[key] for r in a]))
        y = np.nan_to_num(np.array([r[key] for r in b]))
        scale = max(np.abs(x).max(), 1e-300)
        if key == "area_drift":  # already relative to the area: its error is area's
            scale = 1.0
        elif key == "step_error":  # itself a ratio of energy differences that cancel to ~1e-7
            scale = 1e3 * scale  # of the energies: round-off reaches it at ~1e-6 (measured 2e-6)
        elif key == "residual":  # a difference of the power terms: relative to their size
            scale = max(np.abs([r[k] for r in a for k in ("D", "dE_b", "dE_p")]))
        assert np.abs(x - y).max() <= rtol * scale, (key, x, y)


@pytest.mark.skipif(_mpiexec() is None, reason="no mpiexec next to the interpreter or on PATH")
def test_contact_independent_of_partition(tmp_path):
    """Contact energy, node forces and stiffness (depth 2, flagged faces on both ranks) match
    serial."""
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    case = str(Path(__file__).parent / "mpi_contact_case.py")
    r1 = subprocess.run([sys.executable, case, str(tmp_path / "s.npz")], capture_output=True,
                        text=True, env=env, timeout=600)
    assert r1.returncode == 0, r1.stderr
    r2 = subprocess.run([_mpiexec(), "-n", "2", sys.executable, case, str(tmp_path / "p.npz")],
                        capture_output=True, text=True, env=env, timeout=600)
    assert r2.returncode == 0, r2.stderr
    s, p = np.load(tmp_path / "s.npz"), np.load(tmp_path / "p.npz")
    assert int(p["ranks"]) == 2 and int(s["nflagged"]) > 0
    assert int(s["npoints"]) == int(p["npoints"]) and int(s["nflagged"]) == int(p["nflagged"])
    assert float(p["energy"]) == pytest.approx(float(s["energy"]), rel=1e-10)
    scale = np.abs(s["grad"]).max()
    assert np.abs(s["grad"] - p["grad"]).max() <= 1e-10 * scale
    assert np.abs(s["H"]).max() > 0
    assert np.abs(s["H"] - p["H"]).max() <= 1e-10 * np.abs(s["H"]).max()
    # the held contact model (membrane_fem/simulation.py's error estimate) on two ranks
    for r in (s, p):
        assert int(r["held_npairs"]) == int(r["npairs"]) > int(r["fresh_npairs"])
        assert float(r["held_energy"]) == pytest.approx(float(s["energy"]), rel=1e-10)


@pytest.mark.skipif(_mpiexec() is None, reason="no mpiexec next to the interpreter or on PATH")
@pytest.mark.parametrize("linear", ["lu", "lagged"])
def test_repeated_contact_solves_free_their_matrices_on_two_ranks(tmp_path, linear):
    """Every solve with a contact stiffness makes new parallel matrices (H, A + dt H, their
    unassembled sum); on two ranks petsc4py frees dropped ones only in a collective clean-up,
    and an unassembled sum that was an operator not even then: the solver does both."""
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    case = str(Path(__file__).parent / "mpi_memory_case.py")
    r = subprocess.run([_mpiexec(), "-n", "2", sys.executable, case, str(tmp_path / "m.npy"),
                        linear], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    rss = np.load(tmp_path / "m.npy")  # (ranks, solves) in MiB
    growth = rss[:, -1] - rss[:, 10]
    # kept, the matrices of these 20 solves are ~150 MiB per rank (lu), the sums ~55 (lagged)
    assert growth.max() < 30.0, rss
