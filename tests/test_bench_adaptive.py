"""The dt -> 0 reference and the fixed step of equal accuracy (membrane_fem.analysis.fits,
membrane_fem.bench.adaptive: scripts/bench_adaptive.py)."""

import pytest

from membrane_fem.analysis import fits
from membrane_fem.bench import adaptive

DTS = [6e-4, 3e-4, 1.5e-4]


@pytest.mark.parametrize("p", [1.0, 1.6, 2.0])
def test_three_fixed_steps_give_the_limit_and_the_order(p):
    values = [0.031 + 40.0 * d ** p for d in DTS]
    c = fits.converged(DTS, values, order=2.0)
    assert c["from"] == "three steps"
    assert c["order"] == pytest.approx(p, rel=1e-6)
    assert c["value"] == pytest.approx(0.031, rel=1e-9)


def test_two_fixed_steps_use_the_nominal_order():
    values = [0.031 + 40.0 * d ** 2 for d in DTS[:2]]
    assert fits.converged(DTS[:2], values, order=2.0)["value"] == pytest.approx(0.031)
    # the wrong nominal order misses the limit: the answer is only as good as the order
    assert fits.converged(DTS[:2], values, order=1.0)["value"] != pytest.approx(0.031)


def test_values_that_do_not_converge_give_no_limit():
    assert "why" in fits.converged(DTS, [47.0, 68.0, 47.5], order=2.0)
    assert "why" in fits.converged(DTS, [0.03, None, 0.031], order=2.0)
    assert "why" in fits.converged(DTS[:1], [0.03], order=2.0)


@pytest.mark.parametrize("p", [1.0, 2.0])
def test_the_fixed_step_of_equal_accuracy_meets_the_tolerance_exactly(p):
    values = [10.0 * (1.0 + 3e4 ** p * d ** p / 50.0) for d in DTS]  # error (3e4 dt)^p / 50
    c = fits.converged(DTS, values, order=2.0)
    dt = fits.longest_within(DTS, values, c, within=0.02)
    assert (3e4 * dt) ** p / 50.0 == pytest.approx(0.02, rel=1e-6)


def test_an_error_controlled_run_is_refused_as_a_fixed_reference(tmp_path):
    (tmp_path / "scene.toml").write_text("[time]\ndt = 0.0012\ntolerance = 0.1\n")
    with pytest.raises(SystemExit, match="fixed-step references"):
        adaptive.fixed_dt(tmp_path)
    (tmp_path / "scene.toml").write_text("[time]\ndt = 0.0006\nadaptive = false\n")
    assert adaptive.fixed_dt(tmp_path) == 6e-4
    # a run whose step changed on a resume (a schedule of two fixed steps) is not one fixed step
    (tmp_path / "meta.json").write_text(
        '{"resumed": [{"command": "membrane-fem run --resume x --set time.dt=6e-4"}]}')
    with pytest.raises(SystemExit, match="changed on a resume"):
        adaptive.fixed_dt(tmp_path)


def test_the_tolerance_limit_needs_one_error_controlled_run_per_tolerance(tmp_path):
    runs = []
    for name, time in (("a", "tolerance = 0.1"), ("b", "tolerance = 0.05"),
                       ("c", "adaptive = false")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "scene.toml").write_text(f"[time]\ndt = 0.0012\n{time}\n")
        runs.append(tmp_path / name)
    with pytest.raises(SystemExit, match="error-controlled runs"):
        adaptive.tolerance_limit(runs, 0.1)
    (tmp_path / "c" / "scene.toml").write_text("[time]\ndt = 0.0012\ntolerance = 0.1\n")
    with pytest.raises(SystemExit, match="one run per tolerance"):
        adaptive.tolerance_limit(runs, 0.1)
