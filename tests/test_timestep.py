"""Error-controlled time steps (``time.tolerance``; docs/formulation.md, "Error-controlled
steps")."""

from __future__ import annotations

import numpy as np
import pytest

from membrane_fem import scene as sc
from membrane_fem.spectral import fit_rate, growth_rate_theory


def test_tolerance_needs_the_extrapolated_scheme():
    with pytest.raises(sc.SceneError, match="extrapolated"):
        sc.load({"gamma": 1.0, "time": {"t_end": 0.01, "tolerance": 0.1}})
    with pytest.raises(sc.SceneError, match="dt_max"):
        sc.load({"gamma": 1.0, "time": {"t_end": 0.01, "dt": 1e-3, "dt_max": 1e-4}})
    s = sc.load({"gamma": 1.0, "time": {"t_end": 0.01, "tolerance": 0.1,
                                        "scheme": "extrapolated"}})
    assert s["time.dt_max"] == pytest.approx(100 * s["time.dt"])


@pytest.fixture(scope="module")
def controlled():
    """Gamma = 1, l = 4 growth on 412 vertices from the paper's dt, at two tolerances
    (to t = 0.02; fixed steps of 1.2e-3 take 17)."""
    from membrane_fem.simulation import Simulation

    runs = {}
    for tol in (0.1, 0.05):
        s = sc.load({"gamma": 1.0, "mesh": {"vertices": 412},
                     "initial": {"kind": "mode", "l": 4, "amplitude": 1e-3},
                     "time": {"dt": 1.2e-3, "t_end": 0.02, "scheme": "extrapolated",
                              "tolerance": tol},
                     "output": {"shapes": False}})
        rows = Simulation(s).run(None, progress=False)
        runs[tol] = (np.array([r["t"] for r in rows]),
                     np.array([r["mode_amplitude"] for r in rows]), rows)
    return runs


def test_accepted_steps_within_tolerance(controlled):
    for tol, (_, _, rows) in controlled.items():
        err = np.array([r["step_error"] for r in rows[:-2]])  # the last two: cut by t_end
        assert np.all(err <= tol), (tol, err.max())
        assert err[5:].min() > 0.2 * tol, "the controller should use the tolerance, not idle"


def test_controlled_growth_rate(controlled):
    """The controlled runs agree to within 1% of theory (time error; measured 0.6%), and both
    are within 3% of theory (the 412-vertex mesh and the amplitude's nonlinear growth: the
    limit of small tolerances is -1.7% in this window)."""
    theory = float(growth_rate_theory(4, 1.0))
    err = {}
    for tol, (t, a, _) in controlled.items():
        sel = t >= 0.005
        err[tol] = fit_rate(t[sel], a[sel]) / theory - 1
    assert abs(err[0.1] - err[0.05]) < 0.01, err
    assert max(abs(e) for e in err.values()) < 0.03, err


def test_step_follows_the_tolerance(controlled):
    """The estimate is first order in dt (relative to the step's energy decrement), so the
    controlled step is proportional to the tolerance: halving it halves dt."""
    mean_dt = {tol: np.mean([r["dt"] for r in rows[5:-2]]) for tol, (_, _, rows) in
               controlled.items()}
    ratio = mean_dt[0.1] / mean_dt[0.05]
    # err ~ dt gives ratio 2; an estimate that does not shrink with dt (the displacement-based
    # one in docs/formulation.md) drives dt to its floor at both tolerances (ratio ~1), and an
    # err ~ dt^2 estimate gives sqrt(2) = 1.41: both fail the band
    assert 1.6 < ratio < 2.5, mean_dt


def test_roundoff_estimate_is_unresolved_not_rejected():
    """From noise of amplitude 1e-7 a step's energy change is a few ulps of F, and the estimate
    is round-off: without the floor (ENERGY_ROUNDOFF = 0) this run fails at t = 0.0084 with the
    step below time.dt_min = 1.2e-6 (800 vertices; docs/formulation.md). With it such steps are
    accepted as unresolved and take the nominal dt. The floor itself must sit above F's
    round-off: F is translation invariant, and a translated shape's F differs by < 2e-14
    relative (measured up to 1.55e-14 on 3230)."""
    from membrane_fem.simulation import ENERGY_ROUNDOFF, Simulation

    s = sc.load({"gamma": 1.0, "mesh": {"vertices": 800},
                 "initial": {"kind": "noise", "amplitude": 1e-7, "seed": 1},
                 "contact": {"enabled": False},
                 "time": {"dt": 1.2e-3, "t_end": 0.024, "scheme": "extrapolated",
                          "tolerance": 0.1},
                 "output": {"shapes": False}})
    sim = Simulation(s)
    rows = sim.run(None, progress=False)
    err = np.array([r["step_error"] for r in rows[:-1]])
    assert np.isnan(err).sum() == sim.counters.steps_unresolved >= 5, err
    rejected = sim.counters.steps_rejected
    assert rejected <= 2 and len(rows) <= 25, (rejected, len(rows))
    dt = np.array([r["dt"] for r in rows[:-2]])
    after = np.flatnonzero(np.isnan(err[:-2]))[:-1] + 1  # steps that follow an unresolved one
    assert np.all(dt[after] <= 1.2e-3 * (1 + 1e-12)), dt  # blind: not above the nominal step

    x = sim.mesh.geometry.x
    x0 = x.copy()
    f0 = sim.free_energy()
    for shift in (1e-9, 1e-6, 1e-3):
        x[:] = x0 + shift * np.array([1.0, -0.7, 0.3])
        assert abs(sim.free_energy() - f0) <= 0.2 * ENERGY_ROUNDOFF * abs(f0), shift
    x[:] = x0


@pytest.mark.parametrize("hold", [True, False])
def test_second_half_step_holds_the_contact_set(hold):
    """``time.hold_contact``: in an error-controlled step the second half step's contact force
    takes the subdivision and pairs of X^n (as the estimate's E_c does), so that a pair crossing
    r_c or a face changing level within the step cannot make the estimate O(1) whatever dt.
    Without it (measured: Gamma = 0.6, 800 vertices, t = 1.178) the accepted states flipped
    between two contact sets and dt fell from 3e-4 to 1e-10 (docs/robustness.md). Each trial
    evaluates contact at X^n afresh, then at X_{1/2} (held, or afresh without the hold), then
    the two end shapes for the estimate (held)."""
    from membrane_fem.simulation import Simulation

    s = sc.load({"gamma": 1.0, "mesh": {"vertices": 412},
                 "initial": {"kind": "noise", "amplitude": 1e-3, "seed": 1},
                 "contact": {"enabled": True, "cutoff": 0.0},
                 "time": {"dt": 1e-3, "t_end": 2e-3, "scheme": "extrapolated",
                          "tolerance": 0.5, "hold_contact": hold},
                 "output": {"shapes": False}})
    sim = Simulation(s)
    calls = []
    evaluate = sim.contact.evaluate

    def spy(**kw):
        res = evaluate(**kw)
        calls.append((kw.get("hold") is not None, res.npairs))
        return res

    sim.contact.evaluate = spy
    sim.run(None, progress=False)
    held = [c for c in calls if c[0]]
    assert held and calls[0][0] is False
    assert min(n for _, n in calls) > 0  # pairs on the one sheet within r_c: something to hold
    fresh_pairs = None
    pattern = []
    for is_held, npairs in calls:
        if not is_held:
            fresh_pairs = npairs
        else:  # a held evaluation keeps exactly the pairs of the last fresh one
            assert npairs == fresh_pairs
        pattern.append("H" if is_held else "F")
    trial = "FHHH" if hold else "FFHH"
    text = "".join(pattern)
    assert trial in text and ("FFHH" if hold else "FHHH") not in text, text


def test_a_stalled_run_stops_with_its_state_written(tmp_path):
    """``time.stall_steps``: a run whose last N steps together advance t by less than
    time.dt / 1000 stops as failed, with its last state written, instead of stepping on at
    round-off (the stalled Gamma = 0.6 run took 403 steps of ~5e-10 before it was stopped by
    hand). The stall is forced here by a controller that keeps proposing dt / 1e6."""
    import json

    from membrane_fem.simulation import RunFailure, Simulation

    s = sc.load({"gamma": 1.0, "mesh": {"vertices": 412},
                 "time": {"dt": 1e-3, "t_end": 4e-3, "dt_min": 1e-12, "stall_steps": 6},
                 "output": {"every": 2}})
    sim = Simulation(s)
    sim.controller.next_dt = lambda dt, max_speed, error: 1e-9
    (tmp_path / "run").mkdir()
    with pytest.raises(RunFailure, match="stalled: the last 6 steps"):
        sim.run(tmp_path / "run", progress=False)
    status = json.loads((tmp_path / "run" / "status.json").read_text())
    assert status["status"] == "failed" and "stalled" in status["cause"]
    assert status["last_good_t"] == pytest.approx(1e-3 + 6e-9)  # one nominal step, then 6
    assert status["rows"] == 7  # the rows of steps 0-6; the state of step 7 is its last frame
    frames = (tmp_path / "run" / "frames.csv").read_text().splitlines()
    assert float(frames[-1].split(",")[2]) == pytest.approx(1e-3 + 6e-9)
