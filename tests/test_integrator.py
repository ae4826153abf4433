"""The parts of the time loop, each on its own (membrane_fem/controller.py, events.py,
monitors.py, state.py), and the loop with a user's monitor, a user's stop condition and
remeshing without an output folder (membrane_fem/integrator.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from membrane_fem import scene as sc
from membrane_fem.controller import StepController
from membrane_fem.events import EndTime, Events, MaxSteps, Stall, StopAtContact, StopWhen
from membrane_fem.state import Counters, RunFailure, State


def _controller(**time) -> StepController:
    scene = sc.load("growth", {f"time.{k}": v for k, v in time.items()})
    scene["time.max_move"] = 0.01  # what the membrane's build fills in
    return StepController(scene, Counters())


def test_controller_grid_and_next_step():
    ctl = _controller(dt=1e-3, scheme="extrapolated", tolerance=0.05)
    assert ctl.on_grid(1e-3) == 1e-3
    for dt in (3e-4, 7.7e-4, 2.5e-3):  # rounded down to dt 2^(k/8)
        g = ctl.on_grid(dt)
        k = 8 * math.log2(g / 1e-3)
        assert g <= dt and dt / g < 2 ** 0.125 and abs(k - round(k)) < 1e-9
    assert ctl.next_dt(1e-3, 0.0, 0.0) == ctl.on_grid(1.5e-3)  # err 0: grow by at most 1.5
    assert ctl.next_dt(1e-3, 0.0, 0.5) == ctl.on_grid(2e-4)  # err 10 tol: shrink by at most 5
    assert ctl.next_dt(1e-3, 0.0, math.nan) == 1e-3  # unresolved: back to the nominal step
    assert ctl.next_dt(1e-3, 50.0, 0.0) <= 0.95 * 0.01 / 50.0  # the move limit


def test_controller_fixed_steps_and_dt_min():
    ctl = _controller(dt=1e-3)
    assert ctl.next_dt(1e-4, 0.0, 0.0) == pytest.approx(1.5e-4)  # back toward dt, x1.5
    assert ctl.next_dt(9e-4, 0.0, 0.0) == 1e-3  # never above the nominal step
    assert ctl.start_dt(5e-3) == 1e-3  # a resume may shorten time.dt
    tol = _controller(dt=1e-3, scheme="extrapolated", tolerance=0.05, dt_min=5e-4)
    assert tol.retry(1e-3, 0.06, (3, 0.1)) < 1e-3 and tol.counters.steps_rejected == 1
    with pytest.raises(RunFailure, match="lower time.dt_min"):
        tol.retry(6e-4, math.inf, (3, 0.1))


def test_end_time_clips_and_snaps():
    end = EndTime(0.01, 1e-3)
    state = State(t=0.0095)
    assert not end.reached(state) and end.clip(state, 1e-3) == pytest.approx(5e-4)
    assert end.snap(0.01 - 1e-14) == 0.01 and end.reached(State(t=0.01))


def test_row_events():
    state = State(t=0.2)
    assert not StopAtContact(False).after_row(state, {"contact_flagged": 3})
    assert state.t_contact == 0.2  # first contact is kept whatever the stop
    assert StopAtContact(True).after_row(State(), {"contact_flagged": 1})
    scene = sc.load("collapse_reference", {"mesh.vertices": 412, "contact.cutoff": 0.0,
                                 "time.stop_at_contact": True})
    ev = Events(scene, comm=None, state=State(), user=(StopWhen(lambda r: r["E_b"] > 20, "big"),))
    s = State()
    assert ev.after_row(s, {"contact_flagged": 0, "E_b": 25.0}, False) and s.stopped == \
        "stopped_by_big"
    s = State()
    assert ev.after_row(s, {"contact_flagged": 0, "E_b": 25.0}, True) and s.stopped is None


def test_max_steps_and_stall():
    with pytest.raises(RunFailure, match="time.max_steps = 4"):
        MaxSteps(4).check(State(step=4))
    MaxSteps(4).check(State(step=3))
    stall = Stall(3, dt=1e-3, t=0.0)
    state = State()
    for k in range(1, 3):
        state.t = k * 1e-7
        stall.check(state, 1e-7)
    with pytest.raises(RunFailure, match="stalled: the last 3 steps"):
        state.t = 3e-7
        stall.check(state, 1e-7)
    Stall(0, dt=1e-3, t=0.0).check(State(t=0.0), 1e-9)  # 0: off


def test_state_checkpoint_round_trip():
    state = State(step=7, t=0.07, dt=1e-3, resumes=1, remesh_h=0.1,
                  counters=Counters(solves=9, steps_rejected=2, remeshes=1))
    ck = state.checkpoint(dt_trial=8e-4, area0=12.56, rows=8, frames=2, order=2, wall=3.0)
    back = State.from_checkpoint(ck)
    assert (back.step, back.t, back.dt, back.resumes, back.replay) == (7, 0.07, 8e-4, 2, True)
    assert back.counters == state.counters and back.remesh_h == 0.1 and back.wall == 3.0


def test_user_monitor_and_stop_condition():
    import membrane_fem as mf

    seen = []
    result = mf.run("growth", {"mesh.vertices": 412, "time.dt": 1e-3, "time.t_end": 0.01},
                    monitors=(mf.Callback(lambda row: seen.append(row["step"])),),
                    events=(mf.StopWhen(lambda row: row["t"] >= 0.005, "half"),))
    assert result.status == "finished" and result.simulation.state.stopped == "stopped_by_half"
    assert seen == list(range(6)) and result.series["t"][-1] == pytest.approx(0.005)


def test_remeshing_needs_no_output_folder():
    """mesh.remesh_quality in memory: the run of tests/test_remesh.py without a folder."""
    import membrane_fem as mf

    result = mf.run("collapse_reference", {"mesh.vertices": 200, "contact.enabled": False,
                                 "mesh.remesh_quality": 0.6, "time.t_end": 0.01,
                                 "output.every": 5})
    sim = result.simulation
    assert sim.counters.remeshes >= 1 and sim.state.t == pytest.approx(0.01)
    steps = [int(r["step"]) for r in result.rows]
    assert steps[-1] == sim.state.step and sorted(set(steps)) == list(range(steps[-1] + 1))


def test_mesh_failure_remeshes_from_the_last_checkpoint(tmp_path, monkeypatch):
    """An element that would invert (a step-limiter stop) with mesh.remesh_quality: the run goes
    back to its last checkpoint, remeshes that shape and goes on; the folder keeps one
    consistent series (rows after the checkpoint are written again, once)."""
    import json

    import membrane_fem as mf
    from membrane_fem.analysis import read_timeseries
    from membrane_fem.controller import StepController
    from membrane_fem.shapes_vtk import read_pvd

    limit = StepController.limit
    failed = []

    def flaky(self, model, scheme, load, at, dt):
        if at[0] == 7 and not failed:  # once, two steps after the checkpoint of step 5
            failed.append(at)
            raise RunFailure(*at, "1 element(s) would invert (forced)", mesh_failure=True)
        return limit(self, model, scheme, load, at, dt)

    monkeypatch.setattr(StepController, "limit", flaky)
    out = tmp_path / "run"
    result = mf.run("growth", {"mesh.vertices": 412, "time.dt": 1e-3, "time.t_end": 0.012,
                               "output.every": 5, "mesh.remesh_quality": 0.05}, out=out)
    assert failed == [(7, pytest.approx(0.007))] and result.status == "finished"
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "finished" and status["remeshes"] == 1
    ts = read_timeseries(out)
    assert list(ts["step"]) == list(range(13))  # every step once, 5 and 6 not twice
    frames = (out / "frames.csv").read_text().splitlines()[1:]
    assert [int(f.split(",")[1]) for f in frames] == [0, 5, 10, 12]
    assert [k for k, _ in read_pvd(out / "shapes.pvd")] == [0, 1, 2, 3]
    meta = json.loads((out / "meta.json").read_text())
    assert [r["step"] for r in meta["remeshes"]] == [5]


def test_intersecting_frame_stops_with_the_frame_before_to_resume(tmp_path, monkeypatch):
    """With contact, the first written frame that intersects itself stops the run (failed,
    exit 3 from the command line): that frame is written, the checkpoint stays at the frame
    before, status.json names it, and a resume with a larger contact.depth continues from it
    with one consistent series."""
    import json

    import membrane_fem as mf
    from membrane_fem import integrator
    from membrane_fem.analysis import read_timeseries

    real = integrator.self_intersections

    def crossing(x, cells):  # the frame of step 10 "intersects itself" (forced)
        frames.append(1)
        return [(0, 1)] * 3 if len(frames) == 3 else real(x, cells)

    frames: list[int] = []
    monkeypatch.setattr(integrator, "self_intersections", crossing)
    out = tmp_path / "run"
    scene = {"mesh.vertices": 412, "gamma": 1.0, "contact.enabled": True, "time.dt": 1e-3,
             "time.t_end": 0.015, "output.every": 5}
    with pytest.raises(RunFailure, match="passed through itself"):
        mf.run("growth", scene, out=out)
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "failed" and status["step"] == 10
    assert status["last_good_t"] == pytest.approx(0.005)
    assert "--set contact.depth=2" in status["cause"]
    rows = (out / "frames.csv").read_text().splitlines()[1:]
    assert [r.split(",")[1:4:2] for r in rows] == [["0", "0"], ["5", "0"], ["10", "3"]]
    with np.load(out / "checkpoint.npz") as ck:
        assert int(ck["step"]) == 5
    monkeypatch.setattr(integrator, "self_intersections", real)
    resumed = mf.resume_run(out, {"contact.depth": 2})
    assert resumed.status == "finished"
    assert list(read_timeseries(out)["step"]) == list(range(16))
    assert "depth = 2" in (out / "scene.toml").read_text()


def test_a_monitor_may_have_only_some_hooks():
    import membrane_fem as mf

    class Count:  # no base class, one hook
        n = 0

        def row(self, run, row):
            Count.n += 1

    mf.run("relax", {"mesh.vertices": 412, "time.t_end": 0.006}, monitors=(Count(),))
    assert Count.n == 4
