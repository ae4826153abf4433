"""The solver against the linear theory about the sphere (docs/formulation.md, "Linear theory").

sigma_l = l(l+1)/4 (8 pi Gamma - l(l+1)/2): Gamma = 0 gives -4.5, -18, -50 for l = 2, 3, 4.
First-order time stepping has an O(dt) rate error, so growth rates are Richardson-extrapolated
from dt and dt/2 over the same time window (the extrapolation is itself asserted to converge).
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import mode_rate, run_mode
from membrane_fem import analysis
from membrane_fem.spectral import fit_rate, growth_rate_theory

# Gamma = 0: (l, dt) with |sigma| dt = 0.0045 .. 0.005, 30 steps, first 5 skipped (the discrete
# sphere's own mesh-scale relaxation).
# l = 3 and 4 run with the slow tests (the default run stays under 10 minutes)
RELAX = [(2, 1e-3), pytest.param(3, 2.5e-4, marks=pytest.mark.slow),
         pytest.param(4, 1e-4, marks=pytest.mark.slow)]


@pytest.mark.parametrize("l,dt", RELAX)
def test_relaxation_rate_mid_mesh(l, dt):
    theory = float(growth_rate_theory(l, 0.0))
    err = {nv: mode_rate(l, 0.0, dt, nv, 30, 5) / theory - 1 for nv in (412, 800)}
    assert abs(err[800]) < 0.02, err
    assert abs(err[800]) < abs(err[412]), f"no decrease under refinement: {err}"


@pytest.mark.slow
@pytest.mark.parametrize("l,dt", RELAX)
def test_relaxation_rate_refinement_slow(l, dt):
    theory = float(growth_rate_theory(l, 0.0))
    err = [abs(mode_rate(l, 0.0, dt, nv, 30, 5) / theory - 1) for nv in (412, 800, 1578)]
    assert err[2] < err[0] and err[2] < 0.01, err


def _growth(l, vertices, dt):
    r1 = mode_rate(l, 1.0, dt, vertices, 20, 3, amplitude=1e-3)
    r2 = mode_rate(l, 1.0, dt / 2, vertices, 40, 6, amplitude=1e-3)
    return r1, r2, 2 * r2 - r1


@pytest.mark.parametrize("l", [pytest.param(3, marks=pytest.mark.slow), 4,
                               pytest.param(5, marks=pytest.mark.slow),
                               pytest.param(6, marks=pytest.mark.slow)])
def test_growth_rate_gamma1(l):
    theory = float(growth_rate_theory(l, 1.0))
    r1, r2, rx = _growth(l, 412, 4e-4)
    # first-order convergence in dt: halving dt halves the error (within 30%)
    e1, e2, ex = r1 / theory - 1, r2 / theory - 1, rx / theory - 1
    assert abs(ex) < 0.03, (e1, e2, ex)
    assert abs(ex) < abs(e2) < abs(e1), (e1, e2, ex)


@pytest.mark.slow  # default run under 10 minutes (the budget: test_contact_dynamics, bench_budget)
def test_power_residual_linear_in_dt():
    """|D + dE_b + dE_p| / D below 1% during linear growth, shrinking ~linearly with dt."""
    ratios = []
    for dt, n, skip in ((4e-4, 20, 3), (2e-4, 40, 6)):
        _, _, res, _ = run_mode(3, 1.0, dt, 412, n, amplitude=1e-2)
        ratios.append(res[skip:].max())
    assert ratios[0] < 0.01 and ratios[1] < 0.01, ratios
    # halving dt halves a first-order residual (ratio 2); the band allows the fit's noise and
    # fails for an O(1) residual (ratio ~1) or a higher-order one (ratio ~4)
    assert 1.6 < ratios[0] / ratios[1] < 2.5, ratios


@pytest.fixture(scope="module")
def noise_run():
    from membrane_fem import scene as sc
    from membrane_fem.simulation import Simulation

    s = sc.load({"gamma": 0.5, "mesh": {"vertices": 412},
                 "initial": {"kind": "noise", "amplitude": 1e-4, "seed": 7},
                 "analysis": {"spectrum_lmax": 6},
                 "time": {"dt": 1e-3, "t_end": 0.1}, "output": {"shapes": False}})
    return Simulation(s).run(None, progress=False)


@pytest.mark.slow  # default run under 10 minutes (spectral fits: test_spectral)
def test_noise_fastest_degree_is_3(noise_run):
    t = np.array([r["t"] for r in noise_run])
    sel = t >= 0.03
    rates = {l: 0.5 * fit_rate(t[sel], np.array([r[f"S_{l}"] for r in noise_run])[sel])
             for l in range(2, 7)}
    assert max(rates, key=rates.get) == 3, rates
    assert abs(rates[3] / float(growth_rate_theory(3, 0.5)) - 1) < 0.1, rates


@pytest.mark.slow  # shares the noise run; area drift also in test_contact_dynamics
def test_area_drift_100_steps(noise_run):
    assert len(noise_run) == 101
    drift = max(abs(r["area_drift"]) for r in noise_run)
    assert drift < 1e-4, drift


def test_extrapolated_scheme_second_order_at_paper_dt():
    """time.scheme = "extrapolated": Gamma = 1, l = 4 (dominant) growth within 2% of theory at
    the paper's dt = 0.0012, and the rate converges at second order in dt (Euler: first)."""
    theory = float(growth_rate_theory(4, 1.0))
    rates = [mode_rate(4, 1.0, dt, 412, n, skip, amplitude=1e-3, scheme="extrapolated")
             for dt, n, skip in ((1.2e-3, 12, 2), (6e-4, 24, 4), (3e-4, 48, 8))]
    order = np.log2((rates[0] - rates[1]) / (rates[1] - rates[2]))
    assert abs(rates[0] / theory - 1) < 0.02, rates
    # observed order from three dt: 2 for the extrapolated scheme (measured 1.89); Euler gives
    # ~0.9 and would fail
    assert 1.6 < order < 2.4, (order, rates)


def test_energy_changes_match_the_integrated_powers_at_second_order():
    """The budget in integral form (analysis.budget_integral): over the linear growth of
    Gamma = 1, l = 4 (412 vertices, extrapolated steps) the free energy's change plus int D dt
    is the time error of the integral only, O(dt^2): measured 1.2% and 0.33% of int D at
    dt = 1.2e-3 and 6e-4 (0.085% at 3e-4)."""
    from membrane_fem import scene as sc
    from membrane_fem.simulation import Simulation

    frac = []
    for dt, n in ((1.2e-3, 20), (6e-4, 40)):
        s = sc.load({"gamma": 1.0, "initial": {"kind": "mode", "l": 4, "amplitude": 3e-2},
                     "time": {"dt": dt, "t_end": dt * n, "scheme": "extrapolated"},
                     "output": {"shapes": False}, "mesh": {"vertices": 412}})
        rows = Simulation(s).run(None, progress=False)
        ts = {k: np.array([r[k] for r in rows]) for k in rows[0]}
        frac.append(analysis.budget_integral(ts, t0=0.006)["unaccounted_fraction"])
    assert abs(frac[1]) < 0.005, frac
    # second order: a ratio near 4 (first order would give ~2, a jump between rows ~1)
    assert 3.0 < frac[0] / frac[1] < 5.5, frac
