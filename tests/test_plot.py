"""``membrane-fem plot``: the overview figure of a run folder, its regime labels, the CLI and its
exit code for a folder that is not a run; and scripts/fig_power.py's regimes and closure."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from membrane_fem import analysis, plot

ROOT = Path(__file__).resolve().parents[1]
REGIME_NAMES = ("buckling", "smoothing", "folding")


def _cli(*args, cwd=None):
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    return subprocess.run([sys.executable, "-m", "membrane_fem.cli", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=300)


def _run_folder(path: Path, *, gamma: float, contact_from: float | None = None,
                rows: int = 40) -> Path:
    """A synthetic run folder: scene.toml with ``gamma``, timeseries.csv with ``rows`` rows of
    an initial transient (D falling from 1e4), then growth; contact flagged from
    ``contact_from`` on (no contact column if None)."""
    path.mkdir(parents=True)
    (path / "scene.toml").write_text(f'name = "synthetic"\ngamma = {gamma!r}\n')
    t = np.linspace(0.0, 0.04, rows)
    dt = np.r_[0.0, np.diff(t)]
    d = 1e4 * np.exp(-t / 0.002) + 10.0 * np.exp(t / 0.01)
    e_b = 8 * np.pi + 40 * np.exp(-t / 0.002) + 5 * np.tanh(t / 0.02)
    cols = {"step": np.arange(rows), "t": t, "dt": dt, "area": 4 * np.pi + 0 * t,
            "volume": 4 / 3 * np.pi - t, "E_b": e_b, "E_p": -gamma * t, "E_c": 0 * t,
            "D": d, "dE_b": np.gradient(e_b, t), "dE_p": -gamma + 0 * t, "dE_c": 0 * t,
            "area_power": 0.01 * d, "residual": 0.02 * d * (-1) ** np.arange(rows),
            "area_drift": 1e-6 + 0 * t, "min_quality": 0.8 + 0 * t, "max_speed": d / 100}
    cols["residual"][0] = -0.9 * d[0]  # the first step's powers are far from balance
    if contact_from is not None:
        cols["contact_flagged"] = np.where(t >= contact_from, 12.0, 0.0)
        cols["E_c"] = np.where(t >= contact_from, 0.1, 0.0)
    with open(path / "timeseries.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for i in range(rows):
            w.writerow([repr(float(v[i])) for v in cols.values()])
    return path


def _texts(fig) -> list[str]:
    from matplotlib.text import Text

    return [a.get_text() for a in fig.findobj(Text)]


def test_plot_run_writes_png(tmp_path):
    folder = _run_folder(tmp_path / "g1", gamma=1.0, contact_from=0.025)
    out = plot.plot_run(folder)
    assert out == folder / "plot.png" and out.stat().st_size > 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    img = matplotlib.image.imread(out)
    assert img.ndim == 3 and img.shape[0] > 500 and img.shape[1] > 500 and img.shape[2] in (3, 4)
    # an explicit --out in a folder that does not exist yet
    other = plot.plot_run(folder, tmp_path / "figs" / "x.png")
    assert other == tmp_path / "figs" / "x.png" and other.stat().st_size > 0


def test_regimes_drawn_only_where_found(tmp_path):
    """Gamma > 0 with first contact: buckling up to t_b, then smoothing; the same series with
    Gamma = 0 (even with contact flagged), or Gamma > 0 without contact: no regime label."""
    ts = plot.read_run(_run_folder(tmp_path / "g1", gamma=1.0, contact_from=0.025))
    fig, labels = plot.figure(ts, gamma=1.0)
    assert labels[:2] == ["buckling", "smoothing"]
    spans = plot.regime_spans(ts, gamma=1.0)
    t_b = float(ts["t"][np.flatnonzero(ts["contact_flagged"] > 0)[0]])
    assert spans[0][2] == pytest.approx(t_b) and spans[1][1] == pytest.approx(t_b)
    assert spans[0][1] > 0.0  # buckling starts after the initial transient
    assert any(s.startswith("buckling") for s in _texts(fig))

    for gamma, contact in ((0.0, 0.025), (0.0, None), (1.0, None)):
        ts = plot.read_run(_run_folder(tmp_path / f"g{gamma}_{contact}", gamma=gamma,
                                       contact_from=contact))
        fig, labels = plot.figure(ts, gamma=gamma)
        assert labels == [] and plot.regime_spans(ts, gamma=gamma) == []
        drawn = " ".join(_texts(fig))
        assert not any(name in drawn for name in REGIME_NAMES), drawn
    # unknown Gamma (no scene.toml): no regimes either
    folder = _run_folder(tmp_path / "nogamma", gamma=1.0, contact_from=0.025)
    (folder / "scene.toml").unlink()
    assert plot.read_gamma(folder) is None
    assert plot.figure(plot.read_run(folder), gamma=None)[1] == []


def test_initial_transient():
    """Row 0 is always transient; the transient ends at the least D (before t_b); a run whose D
    falls throughout is all transient."""
    t = np.linspace(0, 1, 11)
    d = np.r_[np.linspace(10, 1, 6), np.linspace(2, 6, 5)]
    ts = {"t": t, "D": d, "residual": np.r_[100.0, np.ones(10)]}
    assert plot.transient_end(ts) == 5
    assert plot.closure_after_transient(ts) == pytest.approx(1 / 6)
    assert plot.transient_end({"t": t, "D": np.r_[1.0, np.linspace(2, 6, 10)]}) == 1
    assert plot.transient_end({"t": t, "D": np.linspace(10, 1, 11)}) is None
    assert plot.transient_end(ts, t_b=0.35) == 3  # the least D before t_b
    rising = {"t": t, "D": np.r_[1.0, 2.0, 3.0, 0.5 * np.ones(8)]}
    assert plot.transient_end(rising, t_b=0.25) == 1  # least at row 0: still transient


def test_cli_plot(tmp_path):
    folder = _run_folder(tmp_path / "run", gamma=2.0, contact_from=0.02)
    r = _cli("plot", str(folder))
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.strip()) == folder / "plot.png"
    assert (folder / "plot.png").stat().st_size > 0
    out = tmp_path / "a" / "b.png"
    r = _cli("plot", str(folder), "--out", str(out))
    assert r.returncode == 0, r.stderr
    import matplotlib.image

    assert matplotlib.image.imread(out).shape[0] > 0


def test_cli_plot_needs_no_petsc(tmp_path):
    """The plot command returns before PETSc and MPI are imported."""
    folder = _run_folder(tmp_path / "run", gamma=0.0)
    code = ("import sys; from membrane_fem.cli import main; rc = main(['plot', sys.argv[1]]); "
            "bad = [m for m in ('petsc4py', 'mpi4py', 'dolfinx') if m in sys.modules]; "
            "assert not bad, bad; sys.exit(rc)")
    r = subprocess.run([sys.executable, "-c", code, str(folder)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (folder / "plot.png").is_file()


def test_cli_plot_not_a_run_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    r = _cli("plot", str(tmp_path / "empty"))
    assert r.returncode == 2
    assert "no timeseries.csv" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "empty" / "plot.png").exists()
    r = _cli("plot", str(tmp_path / "missing"))
    assert r.returncode == 2 and "no such folder" in r.stderr
    (tmp_path / "header").mkdir()
    (tmp_path / "header" / "timeseries.csv").write_text("step,t,dt\n")
    r = _cli("plot", str(tmp_path / "header"))
    assert r.returncode == 2 and "no rows" in r.stderr and "Traceback" not in r.stderr


def test_fig_power_regimes_and_closure(tmp_path):
    """scripts/fig_power.py: a Gamma = 0 run has one "whole run" panel, no "buckling"; the
    closure after the initial transient leaves out the transient's rows (row 0 included)."""
    folder = _run_folder(tmp_path / "relax", gamma=0.0)
    out, js = tmp_path / "p.png", tmp_path / "p.json"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "fig_power.py"), str(folder),
                        "--out", str(out), "--json", str(js)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    summary = json.loads(js.read_text())
    assert list(summary["panels"]) == ["whole run"]
    assert summary["t_start_buckling_panel"] is None
    ts = plot.read_run(folder)
    i0 = int(np.argmin(ts["D"]))
    assert summary["initial_transient_end"] == pytest.approx(ts["t"][i0])
    expect = np.abs(ts["residual"][i0:]).max() / ts["D"][i0:].max()
    assert summary["closure_after_initial_transient"] == pytest.approx(expect)
    assert summary["closure_max_abs_residual_over_max_D"] == pytest.approx(0.9)
    assert summary["closure_after_initial_transient"] == pytest.approx(0.02)
    assert out.stat().st_size > 0

    folder = _run_folder(tmp_path / "collapse", gamma=1.0, contact_from=0.025)
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "fig_power.py"), str(folder),
                        "--out", str(out), "--json", str(js)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    summary = json.loads(js.read_text())
    assert list(summary["panels"])[:2] == ["buckling", "smoothing"]
    assert summary["t_start_buckling_panel"] == pytest.approx(summary["initial_transient_end"])


def test_fig_power_draws_the_instantaneous_budget(tmp_path):
    """With budget.csv, the panels get the instantaneous budget's residual per panel and the
    integral form over the panel's rows (the change of F against int D dt)."""
    folder = _run_folder(tmp_path / "collapse", gamma=1.0, contact_from=0.025)
    t = np.linspace(0.0, 0.04, 8)
    d = 10.0 * np.exp(t / 0.01)
    with open(folder / "budget.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "step", "t", "D", "dE_b", "dE_p", "dE_c", "residual",
                    "residual_over_D"])
        for i, (ti, di) in enumerate(zip(t, d, strict=True)):
            w.writerow([i, 5 * i, ti, di, -0.5 * di, -0.5 * di, 0.0, 3e-14 * di, 3e-14])
    js = tmp_path / "p.json"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "fig_power.py"), str(folder),
                        "--out", str(tmp_path / "p.png"), "--json", str(js)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    panels = json.loads(js.read_text())["panels"]
    smoothing = panels["smoothing"]
    assert smoothing["instant_max_abs_residual_over_D"] == pytest.approx(3e-14)
    ts = plot.read_run(folder)
    a, b = smoothing["t"]
    expect = analysis.budget_integral(ts, a, b)["unaccounted_fraction"]
    assert smoothing["integral_unaccounted_fraction"] == pytest.approx(expect)
