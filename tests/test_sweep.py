"""scripts/sweep.py: one folder per Gamma, finished runs skipped, collected into one table."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = str(Path(__file__).resolve().parents[1] / "scripts" / "sweep.py")
SETS = ["--set", "mesh.vertices=412", "--set", "output.shapes=false", "--set",
        "analysis.spectrum_lmax=4", "--set", "initial.amplitude=1e-3"]


def _sweep(*args):
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True,
                          timeout=600)


@pytest.mark.slow
def test_sweep_runs_skips_and_collects(tmp_path):
    out = tmp_path / "sweep"
    r = _sweep("run", "growth", "--gammas", "1,2", "--out", str(out), "--t-end-scale", "0.006",
               *SETS)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "time.dt=0.0003" in r.stdout and "time.t_end=0.0015" in r.stdout  # Gamma = 2
    for g in ("1", "2"):
        assert json.loads((out / f"gamma_{g}" / "status.json").read_text())["status"] == "finished"
    r = _sweep("run", "growth", "--gammas", "1,2", "--out", str(out), "--index", "1", *SETS)
    assert r.returncode == 0 and "finished, skipped" in r.stdout
    table = tmp_path / "table.json"
    r = _sweep("collect", str(out), "--json", str(table))
    assert r.returncode == 0, r.stderr
    collected = json.loads(table.read_text())
    runs = collected["runs"]
    # no contact in a growth run: every refit of the smoothing duration is empty
    assert [x["fit"] for x in collected["fits"]["smoothing_duration_sensitivity"]] == [None] * 9
    assert [x["gamma"] for x in runs] == [1.0, 2.0]
    assert set(runs[0]["growth_rates"]) == {"2", "3", "4"}
