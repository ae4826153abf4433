"""The neck-crossing times and the three-mesh extrapolation (membrane_fem.analysis.fits,
membrane_fem.analysis.neck, membrane_fem.analysis.mesh_convergence: scripts/tf_mesh.py)."""

import pytest

from membrane_fem.analysis import mesh_convergence as mc
from membrane_fem.analysis.fits import at_mesh, band_bars, power_law, richardson, two_mesh
from membrane_fem.analysis.neck import crossing


@pytest.mark.parametrize("p", [0.7, 1.0, 2.0, 3.5])
def test_richardson_recovers_order_and_limit(p):
    h = [0.19, 0.136, 0.096]  # the three meshes' h, unequal ratios
    v = [0.8 + 2.5 * x ** p for x in h]
    c = richardson(h, v)
    assert c["order"] == pytest.approx(p, rel=1e-6)
    assert c["extrapolated"] == pytest.approx(0.8, abs=1e-9)
    assert c["error_finest"] == pytest.approx(2.5 * h[2] ** p, rel=1e-6)


def test_richardson_refuses_differences_that_grow_or_change_sign():
    h = [0.19, 0.136, 0.096]
    assert richardson(h, [1.0, 0.9, 0.7]) is None  # growing differences
    assert richardson(h, [1.0, 0.9, 0.95]) is None  # sign change
    assert richardson(h, [1.0, None, 0.9]) is None


def test_crossing_is_the_last_narrowing_interpolated():
    # the neck passes 0.3 once, widens again, then narrows for good; t_f at the last frame
    run = {"t_f": 6.0, "neck": {"t": [0, 1, 2, 3, 4, 5, 6],
                                "r_neck": [0.5, 0.25, 0.6, None, 0.4, 0.2, 0.1]}}
    assert crossing(run, 0.3) == pytest.approx(4.5)
    assert crossing(run, 0.05) is None
    # t_f earlier than the last frame: what comes after it does not count
    assert crossing({"t_f": 4.0, "neck": run["neck"]}, 0.3) is None
    # not yet at t_f (a run still going): the crossings so far
    assert crossing({"t_f": None, "neck": run["neck"]}, 0.3) == pytest.approx(4.5)


@pytest.mark.parametrize("p", [1.0, 2.0, 2.4])
def test_two_mesh_extrapolation_with_the_right_order_is_exact(p):
    h = [0.19, 0.136, 0.096]
    v = [0.8 + 2.5 * x ** p for x in h]
    assert two_mesh(h, v, p) == pytest.approx(0.8, abs=1e-12)
    # a lower assumed order extrapolates further (a larger correction), a higher one less
    assert two_mesh(h, v, p - 0.3) < 0.8 < two_mesh(h, v, p + 0.3)
    assert two_mesh(h, [1.0, None, 0.9], p) is None
    assert two_mesh(h[:1], v[:1], p) is None


@pytest.mark.parametrize("p", [1.0, 2.0, 2.4])
def test_time_on_a_finer_mesh_follows_the_fitted_law(p):
    h = [0.19, 0.136, 0.096]
    v = [0.8 + 2.5 * x ** p for x in h]
    assert at_mesh(h, v, p, 0.068) == pytest.approx(0.8 + 2.5 * 0.068 ** p, rel=1e-12)
    # at the finest mesh it returns that mesh's value whatever the order; h -> 0 gives t*
    assert at_mesh(h, v, p + 0.5, h[-1]) == pytest.approx(v[-1], rel=1e-12)
    assert at_mesh(h, v, p, 0.0) == pytest.approx(two_mesh(h, v, p), rel=1e-12)
    # a wrong order moves the value on a nearby mesh far less than it moves t*
    near = abs(at_mesh(h, v, p - 0.3, 0.068) - at_mesh(h, v, p, 0.068))
    assert near < 0.5 * abs(two_mesh(h, v, p - 0.3) - 0.8)
    assert at_mesh(h, [1.0, 0.9, None], p, 0.068) is None


def _case(gamma, times, single=True, order=2.0):
    """A synthetic case: t(h) = times(gamma) + h^order on the three meshes."""
    runs = [{"vertices": nv, "gamma": gamma, "h": h, "single_neck": single,
             "t_f": times + 3.0 * h ** order}
            for nv, h in ((412, 0.19), (800, 0.136), (1600, 0.096))]
    h = [r["h"] for r in runs]
    v = [r["t_f"] for r in runs]
    return {"runs": runs, "richardson": {"t_f": richardson(h, v)},
            "two_mesh": {"t_f": {e: two_mesh(h, v, order)
                                 for e in ("low", "mid", "high")}},
            "at_mesh": {"vertices": 3230, "h": 0.068,
                        "t_f": {e: at_mesh(h, v, order, 0.068)
                                for e in ("three-mesh", "low", "mid", "high")}}}


def test_gamma_fit_recovers_the_exponent_of_the_extrapolated_times_only():
    gammas = [0.5, 0.75, 1.0, 1.5, 2.0]
    out = {f"G{g}": _case(g, 0.6 * g ** (-2 / 3)) for g in gammas}
    out["odd shape"] = _case(1.25, 5.0, single=False)  # left out of every fit
    assert mc.order_band(out, ["t_f"]) == pytest.approx((2.0, 2.0), rel=1e-6)
    fits = mc.gamma_fits(out, ["t_f"])["t_f"]
    ext = fits["extrapolated, order mid"]
    assert ext["points"] == 5
    assert ext["exponent"] == pytest.approx(-2 / 3, abs=1e-9)
    # the raw times carry the same mesh shift at every Gamma, which flattens their law
    # (the coarser the mesh, the flatter)
    assert -2 / 3 + 0.02 < fits["1600 vertices"]["exponent"] < fits["800 vertices"]["exponent"]
    # the predicted times on a finer mesh carry a smaller shift: between the finest and the limit
    at = fits["at 3230 vertices, order mid"]
    assert at["points"] == 5
    assert -2 / 3 < at["exponent"] < fits["1600 vertices"]["exponent"]
    shifted = power_law(gammas, [0.6 * g ** (-2 / 3) + 3.0 * 0.068 ** 2 for g in gammas])
    assert at["exponent"] == pytest.approx(shifted["exponent"], abs=1e-9)


def test_band_bars_reach_from_the_middle_to_either_end_of_the_band():
    # the order band's low end can give the larger or the smaller value
    values = [(1.0, {"low": 0.9, "mid": 1.0, "high": 1.2}),
              (2.0, {"low": 0.7, "mid": 0.6, "high": 0.55})]
    bars = band_bars(values)
    assert bars[0].tolist() == pytest.approx([0.1, 0.05])  # below the middle
    assert bars[1].tolist() == pytest.approx([0.2, 0.1])  # above it


def test_backtest_predicts_the_finest_mesh_from_the_coarser_two():
    # t(h) = t* + 3 h^2 exactly: at the right order the finest mesh is predicted exactly
    gammas = [0.5, 1.0, 2.0]
    out = {f"G{g}": _case(g, 0.6 * g ** (-2 / 3)) for g in gammas}
    out["odd shape"] = _case(1.25, 5.0, single=False)  # left out
    check = mc.backtest(out, (2.0, 2.0))
    assert [r["gamma"] for r in check["cases"]] == gammas
    # h scaled from 800 to 1600 vertices as V^(-1/2): 0.136/sqrt(2) = 0.0962, not the 0.096 run
    for r in check["cases"]:
        assert r["mid"] == pytest.approx(r["run"] - 3.0 * 0.096 ** 2 + 3.0 * 0.0962 ** 2, abs=1e-4)
    assert check["fit_predicted_mid"]["exponent"] == pytest.approx(
        check["fit_run"]["exponent"], abs=2e-3)
    # a band around the right order brackets the run: a lower order predicts earlier, a higher later
    wide = mc.backtest(out, (1.0, 3.0))
    assert all(r["low"] < r["run"] < r["high"] for r in wide["cases"])
    assert mc.backtest({"G1": out["G1.0"]}, (2.0, 2.0)) is None  # one case: no fit
