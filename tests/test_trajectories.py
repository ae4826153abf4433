"""Pinned trajectories: representative runs reproduce the stored time series (tests/trajectories).

Each case of ``tests/trajectories/make_pins.py`` (relax, growth, explicit and implicit contact,
error control with rejected steps, resume, remeshing at the start and in contact, tangential
redistribution) is rerun through the command line with its stored arguments and compared with
its pin: every pinned ``timeseries.csv`` column row by row, the ``frames.csv`` rows, the last
frame's node coordinates and the ``status.json`` counters of the run's discrete decisions. The
pins are the reference trajectories (make_pins.py says when they may be regenerated); a change that
should not alter behaviour must pass this test unchanged.

Tolerance. A value ``a`` of the rerun matches the pinned ``b`` when ``|a - b| <= rtol * S`` with
``rtol = 1e-12`` serially and ``1e-8`` on 2 ranks (the partition changes the summation order;
tests/test_mpi.py), NaN matching NaN only (``step_error`` is NaN on the last row). ``S`` is the
column's scale, the largest ``|b|`` over the pinned rows, not ``|b|`` itself: the energy rates
``dE_b``, ``dE_c``, ``residual`` cross or approach zero, where a pointwise relative tolerance
would ask for more than the round-off of the terms they are made of, and a floor of 1 (the
``max(1, |b|)`` style) would be far too loose for small columns (``dt`` ~ 1e-4, ``S_l``,
``mode_amplitude`` ~ 1e-4). Three columns are measured on the scale of what they derive from,
as in tests/test_mpi.py:

* ``area_drift`` = A/A0 - 1 (~1e-7): its round-off is that of the area, so ``S = 1``;
* ``residual`` = D + dE_b + dE_p + dE_c - area_power: ``S`` is the largest of those terms;
* ``step_error``, a ratio of energy differences that cancel to ~1e-7 of the energies: ``S`` is
  1e3 times its own scale (on 2 ranks its round-off reaches 2e-6 of it).

Integer columns (``step``, ``contact_flagged``, the frames' ``frame``, ``step``,
``self_intersections``) and the status counters must be equal; an all-zero pinned column must
stay exactly zero. Columns a newer version adds are ignored; every pinned column must be there.
No time-series column is wall-clock (the timings live in status.json and are not compared);
frames.csv ``shapes_file`` (a file name, format changing) is not pinned (make_pins.FRAME_SKIP).
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import time
from pathlib import Path

import pytest
from trajectories import make_pins as pins

SERIAL_RTOL = 1e-12
MPI_RTOL = 1e-8
#: cases also run on 2 ranks and compared with the serial pins (implicit contact included: its
#: stiffness keeps the same pair terms on every partition, TangentPointContact.stiffness)
MPI_CASES = ["growth", "collapse_explicit", "collapse_implicit"]
#: the default suite reruns these pins (one of each kind: relaxation, implicit contact, error
#: control with rejections, the shipped collapse's bdf2 through a resume, resume, remesh); the
#: others, and the 2-rank and SIGTERM runs, are ``-m slow`` (the default suite's time budget)
DEFAULT_CASES = ("relax", "collapse_implicit", "extrapolated_tol", "bdf2_tol", "resume", "remesh")
#: time-series columns not compared (wall-clock or non-deterministic): none
EXCLUDED_COLUMNS: tuple[str, ...] = ()
#: integer columns: equal
EXACT = ("step", "contact_flagged", "frame", "self_intersections")
#: status.json counters compared (equal): the run's discrete decisions
STATUS_COMPARED = ("steps", "rows", "solves", "max_self_intersections", "redistribution_rejected",
                   "redistribution_undone", "extrapolation_rejected", "steps_rejected",
                   "steps_unresolved", "stopped_at_contact", "stopped_at_neck", "remeshes")
POWER_TERMS = ("D", "dE_b", "dE_p", "dE_c", "area_power")


def _abs_max(values) -> float:
    return max((abs(v) for v in values if not math.isnan(v)), default=0.0)


def column_scales(table: dict) -> dict[str, float]:
    """The scale S of each column of a pinned table (module docstring)."""
    cols = {c: [row[i] for row in table["rows"]] for i, c in enumerate(table["columns"])}
    scales = {c: _abs_max(v) for c, v in cols.items()}
    if "area_drift" in scales:
        scales["area_drift"] = 1.0
    if "residual" in scales:
        scales["residual"] = max(scales[k] for k in POWER_TERMS if k in scales)
    if "step_error" in scales:
        scales["step_error"] *= 1e3
    return scales


def compare_table(pinned: dict, got: dict, rtol: float, what: str, scales=None) -> list[str]:
    """Differences of a rerun table from its pin, as messages (empty: it matches)."""
    problems = []
    scales = scales or column_scales(pinned)
    if len(got["rows"]) != len(pinned["rows"]):
        problems.append(f"{what}: {len(got['rows'])} rows, pinned {len(pinned['rows'])}")
    for i, col in enumerate(pinned["columns"]):
        if col in EXCLUDED_COLUMNS:
            continue
        if col not in got["columns"]:
            problems.append(f"{what}: column {col} missing")
            continue
        j = got["columns"].index(col)
        worst, where = 0.0, None
        for r, (prow, grow) in enumerate(zip(pinned["rows"], got["rows"], strict=False)):
            b, a = prow[i], grow[j]
            if math.isnan(b) or math.isnan(a):
                bad = math.isnan(b) != math.isnan(a)
                err = math.inf if bad else 0.0
            elif col in EXACT:
                err = math.inf if a != b else 0.0
            else:
                s = scales[col]
                err = abs(a - b) / s if s > 0 else (math.inf if a != b else 0.0)
            if err > worst:
                worst, where = err, (r, a, b)
        if worst > rtol:
            r, a, b = where
            problems.append(f"{what}: {col} row {r}: {a!r} != pinned {b!r} "
                            f"(|diff|/scale = {worst:.3g} > {rtol:g})")
    return problems


def compare(pin: dict, got: dict, rtol: float) -> list[str]:
    """Every difference of a rerun folder's record (make_pins.read_folder) from its pin."""
    problems = compare_table(pin["timeseries"], got["timeseries"], rtol, "timeseries.csv")
    # frames.csv t on the time series' t scale
    t_scale = column_scales(pin["timeseries"])["t"]
    frame_scales = {c: t_scale if c == "t" else 0.0 for c in pin["frames"]["columns"]}
    problems += compare_table(pin["frames"], got["frames"], rtol, "frames.csv", frame_scales)
    pl, gl = pin["last_frame"], got["last_frame"]
    for key in ("frame", "step", "shape"):
        if gl[key] != pl[key]:
            problems.append(f"last frame: {key} {gl[key]} != pinned {pl[key]}")
    if abs(gl["t"] - pl["t"]) > rtol * t_scale:
        problems.append(f"last frame: t {gl['t']!r} != pinned {pl['t']!r}")
    if gl["shape"] == pl["shape"]:
        px = [v for node in pl["x"] for v in node]
        gx = [v for node in gl["x"] for v in node]
        x_scale = _abs_max(px)
        dx = max(abs(a - b) for a, b in zip(gx, px, strict=True))
        if not dx <= rtol * x_scale:
            problems.append(f"last frame: x differs by {dx:.3g} (scale {x_scale:.3g})")
    for key in STATUS_COMPARED:
        if key in pin["status"] and got["status"].get(key) != pin["status"][key]:
            problems.append(f"status.json {key}: {got['status'].get(key)} != pinned "
                            f"{pin['status'][key]}")
    if got["status_state"] != "finished":
        problems.append(f"status.json status {got['status_state']}")
    return problems


def _rerun(name: str, out: Path, ranks: int = 1) -> dict:
    pins.run(name, out, ranks=ranks)
    return pins.read_folder(out)


@pytest.mark.parametrize("name", [n if n in DEFAULT_CASES
                                  else pytest.param(n, marks=pytest.mark.slow)
                                  for n in pins.CASES])
def test_serial_trajectory_matches_pin(tmp_path, name):
    pin = pins.load(name)
    assert pin["runs"] == pins.CASES[name]["runs"], "make_pins.CASES changed: regenerate the pin"
    got = _rerun(name, tmp_path / "run")
    problems = compare(pin, got, SERIAL_RTOL)
    assert not problems, "\n".join(problems)
    # what the case is there for (contact, rejected steps, remeshes) still happens
    assert not pins.check_purpose(name, got)


@pytest.mark.skipif(pins.mpiexec() is None, reason="no mpiexec next to the interpreter or on PATH")
@pytest.mark.slow
@pytest.mark.parametrize("name", MPI_CASES)
def test_two_ranks_match_serial_pin(tmp_path, name):
    pin = pins.load(name)
    got = _rerun(name, tmp_path / "run", ranks=2)
    problems = compare(pin, got, MPI_RTOL)
    assert not problems, "\n".join(problems)


@pytest.mark.slow
def test_sigterm_then_resume_gives_the_growth_pin(tmp_path):
    """The growth case stopped by SIGTERM after a few rows (wherever it stops: the step is
    timing-dependent) and resumed gives the pinned uninterrupted trajectory."""
    pin = pins.load("growth")
    out = tmp_path / "term"
    (args,) = pins.CASES["growth"]["runs"]
    proc = subprocess.Popen(pins.command(args, out), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=pins.env(), cwd=pins.ROOT)
    series = out / "timeseries.csv"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if series.exists() and len(series.read_text().splitlines()) > 8:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=300) == 130
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "interrupted" and status["step"] < 20
    r = subprocess.run(pins.command(["run", "--resume", "{out}", "--no-progress"], out),
                       capture_output=True, text=True, env=pins.env(), cwd=pins.ROOT,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    got = pins.read_folder(out)
    # a resume solves its checkpoint's step again: one solve more than the whole run
    got["status"]["solves"] = pin["status"]["solves"]
    problems = compare(pin, got, SERIAL_RTOL)
    assert not problems, (f"stopped at step {status['step']}:\n" + "\n".join(problems))


def test_extended_run_continues_the_uninterrupted_one():
    """The resume pin (growth to t = 0.01, extended to 0.02 by --resume) is the growth pin but for
    round-off (pins only, no run): the first run's last step is t_end - t = 0.001 - 8e-19, its
    row and checkpoint keep that dt, and the extension goes on from it (min(dt_trial, time.dt)),
    off the t = n dt grid by ~1e-18; measured 2.8e-12 of a column's scale (dE_p)."""
    growth, resume = pins.load("growth"), pins.load("resume")
    resume["status"]["solves"] -= 1  # the resume solves its checkpoint's step again
    problems = compare(growth, resume, 1e-11)
    assert not problems, "\n".join(problems)
