"""Regime detectors (membrane_fem/analysis.py) on synthetic time series with known answers."""

import numpy as np
import pytest

from membrane_fem import analysis


def _series(tb=0.04, ts=0.2, t_end=0.5, n=2001, spikes=True):
    """E_b grows until tb, decays with spikes until ts, then slowly (folding)."""
    t = np.linspace(0.0, t_end, n)
    dEb = np.where(t < tb, 500.0, np.where(t < ts, -200.0, -2.0))
    if spikes:
        rng = np.random.default_rng(0)
        mid = (t > tb) & (t < ts)
        dEb[mid] -= 800.0 * (rng.random(mid.sum()) < 0.05)
    Eb = 12.0 + np.concatenate([[0.0], np.cumsum(0.5 * (dEb[1:] + dEb[:-1]) * np.diff(t))])
    flagged = (t >= tb).astype(float) * 100.0
    D = 1000.0 + 0 * t
    return {"t": t, "E_b": Eb, "dE_b": dEb, "contact_flagged": flagged, "D": D,
            "residual": 5.0 * np.sin(40 * t)}


def test_detectors_recover_known_times():
    ts = _series()
    dt = ts["t"][1] - ts["t"][0]
    assert analysis.buckling_time(ts) == pytest.approx(0.04, abs=dt)
    assert analysis.smoothing_end(ts) == pytest.approx(0.2, abs=5 * dt)
    assert analysis.budget_closure(ts) == pytest.approx(0.005, rel=1e-3)
    r = analysis.regimes(ts)
    assert r["smoothing_duration"] == pytest.approx(0.16, abs=6 * dt)


def test_smoothing_not_reached_and_no_contact():
    ts = _series(ts=0.6)  # the run ends while E_b still falls fast
    assert analysis.smoothing_end(ts) is None
    ts = _series()
    ts["contact_flagged"][:] = 0.0
    assert analysis.buckling_time(ts) is None and analysis.smoothing_end(ts) is None
    with pytest.raises(ValueError, match="fraction"):
        analysis.smoothing_end(_series(), fraction=1.5)


def test_reads_a_run_folder(tmp_path):
    (tmp_path / "timeseries.csv").write_text("step,t,E_b\n0,0.0,1.5\n1,0.1,2.5\n")
    ts = analysis.read_timeseries(tmp_path)
    assert list(ts) == ["step", "t", "E_b"] and ts["E_b"][1] == 2.5
