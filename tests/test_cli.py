"""The command line: outputs of a good run, and a clear error plus non-zero exit for bad input."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from membrane_fem.testing import BAD, BAD_MESHES, TINY, mesh_file


def _cli(*args, cwd=None):
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    return subprocess.run([sys.executable, "-m", "membrane_fem.cli", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=600)


def _rows(path: Path) -> list[dict[str, float]]:
    with open(path) as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def test_run_writes_results(tmp_path):
    out = tmp_path / "relax"
    r = _cli("run", "relax", "--out", str(out), *TINY)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "status.json").read_text())["status"] == "finished"
    meta = json.loads((out / "meta.json").read_text())
    assert meta["ranks"] == 1 and "dolfinx" in meta["versions"]
    rows = _rows(out / "timeseries.csv")
    assert len(rows) == 5
    for col in ("t", "area", "volume", "E_b", "E_p", "E_c", "D", "residual", "min_quality",
                "mode_amplitude"):
        assert col in rows[0]
    assert rows[-1]["mode_amplitude"] < rows[0]["mode_amplitude"]  # Gamma = 0 mode decays
    with open(out / "frames.csv") as f:
        shapes = [r["shapes_file"] for r in csv.DictReader(f)]
    assert shapes == ["shapes/0000.vtu", "shapes/0001.vtu"]  # steps 0 and 4
    assert all((out / name).is_file() for name in shapes)
    assert (out / "shapes.pvd").read_text().count("<DataSet ") == 2
    assert "gamma = 0.0" in (out / "scene.toml").read_text()
    from membrane_fem import scene as sc

    resolved = sc.load(str(out / "scene.toml"))  # the written scene re-runs as it was
    assert resolved["mesh.vertices"] == 412 and resolved["time.dt"] == 0.001
    # never overwrite without --overwrite
    r = _cli("run", "relax", "--out", str(out), *TINY)
    assert r.returncode == 2 and "--overwrite" in r.stderr


@pytest.mark.parametrize("extra,message", BAD)
def test_bad_scene_values(tmp_path, extra, message):
    out = tmp_path / "out"
    r = _cli("run", "relax", "--out", str(out), *TINY, *extra)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr
    assert not (out / "status.json").exists()


@pytest.mark.parametrize("kind,message", BAD_MESHES)
def test_bad_meshes(tmp_path, kind, message):
    out = tmp_path / "out"
    path = mesh_file(tmp_path, kind)
    r = _cli("run", "relax", "--out", str(out), *TINY, "--set", f"mesh.file='{path}'")
    assert r.returncode == 2, r.stderr
    assert message in r.stderr


def test_unknown_scene_and_unwritable_output(tmp_path):
    r = _cli("run", "nonexistent", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "shipped" in r.stderr
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = _cli("run", "relax", "--out", str(blocker / "sub"), *TINY)
    assert r.returncode == 2 and "output folder" in r.stderr


def test_blow_up_stops_cleanly(tmp_path):
    """Explicit bending far above its stability limit: a clear stop, the last good state kept."""
    out = tmp_path / "boom"
    r = _cli("run", "relax", "--out", str(out), "--set", "mesh.vertices=412",
             "--set", "bending.implicit=false", "--set", "time.dt=0.01",
             "--set", "time.t_end=2.0", "--no-progress")
    assert r.returncode == 3, r.stderr
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "failed"
    assert "step" in r.stderr and status["cause"]
    rows = _rows(out / "timeseries.csv")
    assert len(rows) == status["rows"] and all(np.isfinite(v) for v in rows[-1].values())
    with open(out / "frames.csv") as f:
        last = list(csv.DictReader(f))[-1]  # the last good state is the last frame
    assert float(last["t"]) == status["last_good_t"] and (out / last["shapes_file"]).is_file()
    assert last["shapes_file"] in (out / "shapes.pvd").read_text()


def test_start_up_transient_below_dt_min_says_what_to_do(tmp_path):
    """From strong noise at a small Gamma the first solve moves fast, and the move limit needs
    dt below time.dt_min: the stop names the remedy, and with it the same run goes on (the
    Gamma = 0.2 Fig. 1 run on 3230 vertices met this at the default dt_min)."""
    args = ["--set", "gamma=0.2", "--set", "mesh.vertices=412", "--set", "contact.cutoff=0",
            "--set", "time.dt=0.03", "--set", "time.t_end=0.03", "--set",
            "initial.amplitude=0.01", "--set", "time.tolerance=0", "--no-progress"]
    out = tmp_path / "stall"
    r = _cli("run", "collapse_reference", "--out", str(out), *args, "--set", "time.dt_min=0.003")
    assert r.returncode == 3, r.stderr
    status = json.loads((out / "status.json").read_text())
    assert status["step"] == 0 and "lower time.dt_min" in status["cause"]
    ok = tmp_path / "ok"
    r = _cli("run", "collapse_reference", "--out", str(ok), *args, "--set", "time.dt_min=1e-5")
    assert r.returncode == 0, r.stderr
    rows = _rows(ok / "timeseries.csv")
    assert min(row["dt"] for row in rows) < 0.003 and rows[-1]["t"] == pytest.approx(0.03)


def test_error_control_below_dt_min_says_what_to_do(tmp_path):
    """The error control's first step on the noise is rejected down to dt_min: the stop names
    both remedies (the Gamma = 1 collapse on 3230 vertices at time.tolerance = 0.025 needs
    dt = 6e-8 at the start, below the default time.dt / 1000)."""
    out = tmp_path / "tight"
    r = _cli("run", "collapse_reference", "--out", str(out), "--set", "mesh.vertices=412",
             "--set", "contact.cutoff=0", "--set", "time.scheme=extrapolated",
             "--set", "time.tolerance=0.025", "--set", "time.dt_min=0.0011",
             "--set", "time.t_end=0.0012", "--no-progress")
    assert r.returncode == 3, r.stderr
    status = json.loads((out / "status.json").read_text())
    assert status["step"] == 0 and "error control" in status["cause"]
    assert "lower time.dt_min" in status["cause"] and "raise time.tolerance" in status["cause"]
