"""Checkpoint and --resume: a run killed with SIGKILL and resumed gives the uninterrupted series."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_cli import _cli, _rows
from test_mpi import _mpiexec
from test_shapes_vtk import assert_series

ARGS = ["growth", "--set", "mesh.vertices=412", "--set", "time.dt=0.001",
        "--set", "time.t_end=0.04", "--set", "output.every=5", "--no-progress"]


def _killed_run(out, after_rows: int, sig=signal.SIGKILL):
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    proc = subprocess.Popen([sys.executable, "-m", "membrane_fem.cli", "run", *ARGS,
                             "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=env)
    series = out / "timeseries.csv"
    deadline = time.time() + 300
    while time.time() < deadline:
        if series.exists() and len(series.read_text().splitlines()) > after_rows:
            break
        time.sleep(0.05)
    proc.send_signal(sig)
    code = proc.wait()
    assert (out / "checkpoint.npz").exists()
    return code


def _compare(a, b, tol):
    assert [r["step"] for r in a] == [r["step"] for r in b]
    for key in a[0]:
        x = np.array([r[key] for r in a])
        y = np.array([r[key] for r in b])
        scale = max(np.abs(x).max(), 1e-300)
        if key == "area_drift":
            scale = 1.0
        elif key == "residual":
            scale = max(np.abs([r[k] for r in a for k in ("D", "dE_b", "dE_p")]))
        assert np.abs(x - y).max() <= tol * scale, (key, np.abs(x - y).max() / scale)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ck") / "whole"
    r = _cli("run", *ARGS, "--out", str(out))
    assert r.returncode == 0, r.stderr
    return _rows(out / "timeseries.csv"), out


def test_sigkill_then_resume_matches_uninterrupted(tmp_path, reference):
    rows, whole = reference
    out = tmp_path / "killed"
    _killed_run(out, after_rows=17)
    r = _cli("run", "--resume", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "resuming at step" in r.stderr
    _compare(rows, _rows(out / "timeseries.csv"), 1e-10)
    frames = (out / "frames.csv").read_text().splitlines()[1:]
    steps = [int(line.split(",")[1]) for line in frames]
    assert steps == sorted(set(steps)) == list(range(0, 41, 5))  # no duplicate, none lost
    assert len(assert_series(out)) == len(frames)  # one shape series, nothing stale


@pytest.mark.slow  # default run under 10 minutes; the SIGKILL resume test stays
def test_sigterm_records_the_checkpoint_and_resumes(tmp_path, reference):
    """SIGTERM (a batch system's time limit): the run stops after the current step with a
    checkpoint of it, exit code 130, status.json says interrupted and from which step, and the
    resumed series equals the uninterrupted one."""

    rows, _ = reference
    out = tmp_path / "term"
    assert _killed_run(out, after_rows=12, sig=signal.SIGTERM) == 130
    status = json.loads((out / "status.json").read_text())
    # the loop stops after the step it is in, with a checkpoint of that very step
    assert status["status"] == "interrupted" and status["checkpoint_step"] == status["step"]
    r = _cli("run", "--resume", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    _compare(rows, _rows(out / "timeseries.csv"), 1e-10)


@pytest.mark.slow  # default run under 10 minutes; 2 ranks against serial stays (test_mpi)
@pytest.mark.skipif(_mpiexec() is None, reason="no mpiexec")
def test_resume_on_two_ranks(tmp_path, reference):
    rows, _ = reference
    out = tmp_path / "killed"
    _killed_run(out, after_rows=12)
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    r = subprocess.run([_mpiexec(), "-n", "2", sys.executable, "-m", "membrane_fem.cli", "run",
                        "--resume", str(out), "--no-progress"], capture_output=True, text=True,
                       env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    _compare(rows, _rows(out / "timeseries.csv"), 1e-8)


def test_resume_refuses_mismatches(tmp_path, reference):
    _, whole = reference
    r = _cli("run", "relax", "--resume", str(whole))
    assert r.returncode == 2 and "does not match" in r.stderr
    r = _cli("run", "--resume", str(whole), "--set", "gamma=2")
    assert r.returncode == 2 and "may only change" in r.stderr
    r = _cli("run", "--resume", str(tmp_path))
    assert r.returncode == 2 and "no scene.toml" in r.stderr


def test_resume_extends_a_finished_run(tmp_path, reference):
    rows, whole = reference
    import shutil

    out = tmp_path / "more"
    shutil.copytree(whole, out)
    r = _cli("run", "--resume", str(out), "--set", "time.t_end=0.05", "--no-progress")
    assert r.returncode == 0, r.stderr
    longer = _rows(out / "timeseries.csv")
    assert len(longer) == 51 and longer[-1]["t"] == pytest.approx(0.05)
    _compare(rows, longer[: len(rows)], 0.0)


def test_resume_with_a_shorter_step(tmp_path, reference):
    """``time.dt`` on a resume: the steps from the checkpoint on are the new nominal step
    (a time-step study from one state), the rows before it unchanged."""
    rows, whole = reference
    import shutil

    out = tmp_path / "half"
    shutil.copytree(whole, out)
    r = _cli("run", "--resume", str(out), "--set", "time.t_end=0.05", "--set", "time.dt=0.0005",
             "--set", "time.dt_min=1e-9", "--no-progress")
    assert r.returncode == 0, r.stderr
    longer = _rows(out / "timeseries.csv")
    assert len(longer) == len(rows) + 20 and longer[-1]["t"] == pytest.approx(0.05)
    assert all(row["dt"] == pytest.approx(0.0005) for row in longer[len(rows):])
    assert np.diff([row["t"] for row in longer[len(rows) - 1:]]) == pytest.approx(0.0005)
    _compare(rows, longer[: len(rows)], 0.0)
    import tomllib

    stored = tomllib.loads((out / "scene.toml").read_text())["time"]
    assert stored["dt"] == 0.0005 and stored["dt_min"] == 1e-9
    # each resume records its command and the code it ran (which may differ from the start's)
    resumed = json.loads((out / "meta.json").read_text())["resumed"][-1]
    assert "time.dt_min=1e-9" in resumed["command"]
    in_git = (Path(__file__).resolve().parents[1] / ".git").exists()
    pattern = r"[0-9a-f]{40}(-dirty)?" if in_git else r"unknown|[0-9a-f]{40}(-dirty)?"
    assert re.fullmatch(pattern, resumed["git"]), resumed["git"]


def test_resume_with_a_longer_step_needs_its_dt_max(tmp_path, reference):
    """A longer ``time.dt`` on a resume needs ``time.dt_max`` raised with it (the stored one is
    the old step for fixed steps): refused with a clear error without it, taken with it."""
    rows, whole = reference
    import shutil

    out = tmp_path / "double"
    shutil.copytree(whole, out)
    r = _cli("run", "--resume", str(out), "--set", "time.t_end=0.05", "--set", "time.dt=0.002",
             "--no-progress")
    assert r.returncode == 2 and "time.dt_max" in r.stderr
    r = _cli("run", "--resume", str(out), "--set", "time.t_end=0.05", "--set", "time.dt=0.002",
             "--set", "time.dt_max=0.002", "--no-progress")
    assert r.returncode == 0, r.stderr
    longer = _rows(out / "timeseries.csv")
    assert longer[-1]["t"] == pytest.approx(0.05)
    new = [row["dt"] for row in longer[len(rows) - 1: -1]]  # the steps taken after the resume
    # back to the nominal step at most x1.5 per step (the step limiter's rule), then at it
    assert max(new) == pytest.approx(0.002) and sum(d == pytest.approx(0.002) for d in new) >= 3
    _compare(rows, longer[: len(rows)], 0.0)


def test_resume_switching_on_redistribution_keeps_one_consistent_series(tmp_path, reference):
    """A resume may switch on what only changes the future (redistribution, here): the series
    gains the new column, NaN on the rows before, and every row has every column."""
    rows, whole = reference
    import csv
    import shutil

    out = tmp_path / "ale"
    shutil.copytree(whole, out)
    r = _cli("run", "--resume", str(out), "--set", "time.t_end=0.05",
             "--set", "mesh.redistribute=true", "--no-progress")
    assert r.returncode == 0, r.stderr
    with open(out / "timeseries.csv") as f:
        table = list(csv.reader(f))
    assert table[0][-1] == "redistribution_move"
    # the overrides are the run's settings from now on: a later resume keeps them
    assert "redistribute = true" in (out / "scene.toml").read_text()
    assert all(len(line) == len(table[0]) for line in table)
    longer = _rows(out / "timeseries.csv")
    assert len(longer) == 51
    assert np.isnan(longer[len(rows) - 1]["redistribution_move"])
    assert longer[-1]["redistribution_move"] > 0  # the passes ran after the resume
    _compare(rows, [{k: v for k, v in row.items() if k != "redistribution_move"}
                    for row in longer[: len(rows)]], 0.0)


def test_rewind_to_a_frame_resumes_from_there(tmp_path):
    """scripts/rewind.py: a copy of a run whose checkpoint is an earlier written frame; its
    resume rewrites the rows after that frame as the run had them (Euler: no scheme history),
    and the original folder is untouched."""
    args = ["growth", "--set", "mesh.vertices=412", "--set", "time.dt=0.001", "--set",
            "time.t_end=0.02", "--set", "output.every=5", "--set", "time.scheme=euler",
            "--no-progress"]
    whole = tmp_path / "whole"
    assert _cli("run", *args, "--out", str(whole)).returncode == 0
    rows = _rows(whole / "timeseries.csv")
    back = tmp_path / "back"
    r = subprocess.run([sys.executable, str(Path(__file__).parents[1] / "scripts" / "rewind.py"),
                        str(whole), "--frame", "2", "--out", str(back)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    with np.load(back / "checkpoint.npz") as ck:
        assert int(ck["step"]) == 10 and not any(k.startswith("history_") for k in ck.files)
    r = _cli("run", "--resume", str(back), "--no-progress")
    assert r.returncode == 0, r.stderr
    _compare(rows, _rows(back / "timeseries.csv"), 1e-12)
    frames = (back / "frames.csv").read_text().splitlines()
    assert [f.split(",")[1] for f in frames[1:]] == ["0", "5", "10", "15", "20"]
    assert _rows(whole / "timeseries.csv") == rows
    r = subprocess.run([sys.executable, str(Path(__file__).parents[1] / "scripts" / "rewind.py"),
                        str(whole), "--frame", "1", "--out", str(back)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode != 0 and "exists" in r.stderr
