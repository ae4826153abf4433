"""Regime detectors (membrane_fem/analysis/) on synthetic time series with known answers."""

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


def test_budget_integral_finds_an_energy_jump_no_power_accounts_for():
    t = np.linspace(0.0, 1.0, 401)
    # E_b, E_p, E_c with their rates, and D closing the balance exactly
    ts = {"t": t, "E_b": np.cos(3 * t), "dE_b": -3 * np.sin(3 * t), "E_p": -t ** 2,
          "dE_p": -2 * t, "E_c": np.exp(t), "dE_c": np.exp(t), "area_power": 0.1 + 0 * t}
    ts["D"] = -(ts["dE_b"] + ts["dE_p"] + ts["dE_c"]) + ts["area_power"]
    b = analysis.budget_integral(ts)
    assert b["rows"] == 401 and abs(b["unaccounted"]) < 1e-4 * b["int_D"], b
    assert max(abs(b[f"jump_{k}"]) for k in "bpc") < 1e-4, b
    ts["E_c"] = ts["E_c"] + 0.25 * (t > 0.5)  # e.g. contact pairs entering r_c between rows
    b = analysis.budget_integral(ts)
    assert b["jump_c"] == pytest.approx(0.25, abs=1e-4) and abs(b["jump_b"]) < 1e-4
    assert b["unaccounted"] == pytest.approx(0.25, abs=1e-4)
    assert analysis.budget_integral(ts, t0=0.0, t1=0.4)["jump_c"] == pytest.approx(0, abs=1e-5)
    with pytest.raises(ValueError, match="fewer than two rows"):
        analysis.budget_integral(ts, t0=2.0)
    # the left rule is first order: its error on the smooth part is ~ dt/2 * d(rate)/dt
    left = analysis.budget_integral(ts, t0=0.0, t1=0.4, rule="left")
    assert 1e-4 < abs(left["jump_b"]) < 5e-3, left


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


def _revolve(profile: np.ndarray, n_phi: int = 120) -> np.ndarray:
    """Points of the surface of revolution about z of a (rho, z) profile, tilted."""
    phi = np.linspace(0.0, 2 * np.pi, n_phi, endpoint=False)
    rho, z = profile[:, :1], profile[:, 1:]
    pts = np.stack([rho * np.cos(phi), rho * np.sin(phi), z + 0.0 * phi],
                   axis=-1).reshape(-1, 3)
    q, _ = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))
    return pts @ q.T + [0.3, -0.2, 0.1]


def _stomatocyte(rn=0.1, rt=0.1, zc=0.8, zi=0.2, m=400, m_neck=None):
    """Pole to pole: outer sphere up to the mouth, around the toroidal neck (least radius rn at
    height zc, tube radius rt), down the inner sphere to its pole, as a (rho, z) profile."""
    R1 = np.hypot(rn + rt, zc + rt)
    t1 = np.linspace(np.pi, np.arctan2(rn + rt, zc + rt), m)
    outer = np.column_stack([R1 * np.sin(t1), R1 * np.cos(t1)])
    f = np.linspace(np.pi / 2, -np.pi / 2, (m_neck or m // 4) + 2)[1:-1]
    neck = np.column_stack([rn + rt - rt * np.cos(f), zc + rt * np.sin(f)])
    R2 = np.hypot(rn + rt, zc - rt - zi)
    t2 = np.linspace(np.arctan2(rn + rt, zc - rt - zi), np.pi, m)
    inner = np.column_stack([R2 * np.sin(t2), zi + R2 * np.cos(t2)])
    return np.vstack([outer, neck, inner])


@pytest.mark.parametrize("rn", [0.05, 0.1, 0.2])
def test_neck_radius_of_a_stomatocyte(rn):
    x = _revolve(_stomatocyte(rn=rn))
    out = analysis.neck_radius(x, bin_width=0.01)
    assert out["r_neck"] == pytest.approx(rn, abs=0.01)
    assert out["r_mouth"] > out["r_neck"]


def test_no_neck_on_closed_shapes_and_the_mouth_of_an_open_cup():
    t = np.linspace(0, np.pi, 300)
    sphere = _revolve(np.column_stack([np.sin(t), np.cos(t)]))
    assert analysis.neck_radius(sphere, bin_width=0.01) is None
    f = np.linspace(0, 2 * np.pi, 300, endpoint=False)  # a ring: both ends open, no mouth
    ring = _revolve(np.column_stack([1.0 + 0.3 * np.cos(f), 0.3 * np.sin(f)]))
    assert analysis.neck_radius(ring, bin_width=0.01) is None
    # a cup: outer and inner spherical caps joined by a rim, mouth radius ~0.6
    tt = np.linspace(np.arcsin(0.6), np.pi, 300)
    cup = np.vstack([np.column_stack([np.sin(tt), np.cos(tt)]),
                     np.column_stack([0.8 * np.sin(tt), 0.8 * np.cos(tt) + 0.1])])
    out = analysis.neck_radius(_revolve(cup), bin_width=0.01)
    assert out is not None and out["r_neck"] == pytest.approx(out["r_mouth"])
    assert 0.4 < out["r_neck"] < 0.65


def test_moment_spread_of_surfaces_of_revolution_and_a_stretched_one():
    """0 for any (tilted, shifted) surface of revolution; stretching one perpendicular axis by
    1 + d multiplies its moment by (1 + d)^2, so the spread is 2((1+d)^2 - 1) / ((1+d)^2 + 1)."""
    x = _revolve(_stomatocyte(rn=0.1))
    assert analysis.moment_spread(x) < 1e-12
    t = np.linspace(0, np.pi, 300)
    flat = np.column_stack([np.sin(t), 0.3 * np.cos(t)])  # an oblate disc: axis = least moment
    assert analysis.moment_spread(_revolve(flat)) < 1e-12
    phi = np.linspace(0.0, 2 * np.pi, 120, endpoint=False)
    rho, z = flat[:, :1], flat[:, 1:]
    d = 0.1
    pts = np.stack([rho * np.cos(phi), (1 + d) * rho * np.sin(phi), z + 0.0 * phi],
                   axis=-1).reshape(-1, 3)
    expected = 2 * ((1 + d) ** 2 - 1) / ((1 + d) ** 2 + 1)
    assert analysis.moment_spread(pts) == pytest.approx(expected, rel=1e-9)


def test_cup_time_is_the_first_axisymmetric_frame_after_contact():
    # a wrinkled collapse stays nearly isotropic just after contact (0.004 at t = 0.1), then
    # folds asymmetrically (0.3) and smooths into the cup
    necks = {"t": np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5]),
             "spread": np.array([0.003, 0.004, 0.3, 0.05, 0.015, 0.01])}
    assert analysis.cup_time(necks, 0.05) == pytest.approx(0.4)
    assert analysis.cup_time(necks, 0.05, spread=0.06) == pytest.approx(0.3)
    assert analysis.cup_time(necks, None) is None
    assert analysis.cup_time(necks, 0.05, spread=0.005) is None
    assert analysis.cup_time(necks, 0.6) is None  # no frame after contact


def test_neck_series_and_folding_time(tmp_path):
    """Frames whose neck closes: the neck series recovers the radii, and t_f is the first frame
    with r_neck <= resolution x h."""
    frames = tmp_path / "frames"
    frames.mkdir()
    radii = [0.3, 0.2, 0.1, 0.05]
    for k, rn in enumerate(radii):
        x = _revolve(_stomatocyte(rn=rn))
        cells = np.array([[130, 250, 370, 490, 610, 730]])  # only used for the edge length h
        np.savez(frames / f"{k:04d}.npz", x=x, cells=cells, t=0.1 * k, step=k)
    necks = analysis.neck_series(tmp_path)
    assert np.allclose(necks["t"], [0.0, 0.1, 0.2, 0.3])
    (tmp_path / "frames.csv").write_text("frame,step,t,self_intersections,shapes_file\n"
                                         + "".join(f"{k},{k},{0.1 * k},0,shapes/{k:04d}.vtu\n"
                                                   for k in range(3)))
    assert np.allclose(analysis.neck_series(tmp_path)["t"], [0.0, 0.1, 0.2])  # listed only
    (tmp_path / "frames.csv").unlink()
    assert np.allclose(necks["r_neck"], radii, atol=0.015)
    assert np.all(necks["h"] > 0)
    assert np.all(necks["spread"] < 1e-12)  # surfaces of revolution
    fake = {"t": necks["t"], "r_neck": necks["r_neck"], "h": np.full(4, 0.15)}
    assert analysis.folding_time(fake) == pytest.approx(0.2)  # r = 0.1 is the first <= 0.15
    assert analysis.folding_time(fake, resolution=0.5) == pytest.approx(0.3)
    assert analysis.folding_time(fake, resolution=0.1) is None
    assert analysis.folding_time(fake, after=0.25) == pytest.approx(0.3)
    # between the frames: r - h = 0.05 at t = 0.1 and -0.05 at t = 0.2 cross at 0.15
    assert analysis.folding_time(fake, interpolate=True) == pytest.approx(0.15, abs=0.01)
    lin = {"t": np.arange(5) * 0.1, "r_neck": 0.4 - np.arange(5) * 0.1, "h": np.full(5, 0.15)}
    assert analysis.folding_time(lin, interpolate=True) == pytest.approx(0.25)
    assert analysis.folding_time(lin) == pytest.approx(0.3)
    # a one-frame narrow "neck" between dents (a wrinkled collapse) is not the end of folding
    blip = {"t": np.arange(6) * 0.1, "r_neck": np.array([0.6, 0.05, 0.5, 0.3, 0.2, 0.1]),
            "h": np.full(6, 0.15)}
    assert analysis.folding_time(blip) == pytest.approx(0.5)
    blip["r_neck"][3] = np.nan  # the narrowing frames must all have a neck
    assert analysis.folding_time(blip) is None


def test_stop_at_neck_ends_the_run_at_the_first_frame_at_the_resolution(tmp_path, monkeypatch):
    """time.stop_at_neck applies folding_time's criterion to every written frame: the run ends,
    finished, at the first frame whose neck radius is at most the mean edge length."""
    import json

    from mpi4py import MPI

    from membrane_fem import scene as sc
    from membrane_fem.output import prepare_folder
    from membrane_fem.simulation import Simulation

    calls = []

    def fake_neck(x, cells=None, **_):  # a neck that narrows by 0.05 per frame, from 0.3
        calls.append(len(x))
        return {"r_neck": 0.3 - 0.05 * (len(calls) - 1), "z_neck": 0.0, "r_mouth": 1.0}

    monkeypatch.setattr(analysis.neck, "neck_radius", fake_neck)  # what frame_neck calls
    s = sc.load("relax", {"mesh.vertices": 200, "time.dt": 1e-3, "time.t_end": 0.1,
                          "output.every": 2, "time.stop_at_neck": True})
    out = prepare_folder(MPI.COMM_WORLD, tmp_path / "run", False)
    sim = Simulation(s)
    rows = sim.run(out, progress=False)
    ncalls = len(calls)
    h = analysis.neck_series(out)["h"][-1]  # 200 vertices: h ~ 0.27
    # the first frame with r <= h, and at least the third frame (the neck must have narrowed
    # over three frames)
    expected = max(2, int(np.ceil((0.3 - h) / 0.05 - 1e-12)))
    assert sim.stopped_at_neck and ncalls == expected + 1
    assert len(rows) == 2 * expected + 1
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "finished" and status["stopped_at_neck"]


def _revolve_mesh(profile: np.ndarray, n_phi: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """A closed triangulated surface of revolution of a (rho, z) profile that starts and ends
    on the axis (two poles), tilted and shifted; outward orientation is not assumed."""
    rings = profile[1:-1]
    phi = np.linspace(0.0, 2 * np.pi, n_phi, endpoint=False)
    pts = np.stack([rings[:, :1] * np.cos(phi), rings[:, :1] * np.sin(phi),
                    rings[:, 1:] + 0.0 * phi], axis=-1).reshape(-1, 3)
    x = np.vstack([[0.0, 0.0, profile[0, 1]], pts, [0.0, 0.0, profile[-1, 1]]])
    m, top = len(rings), len(x) - 1

    def v(i, j):
        return 1 + i * n_phi + j % n_phi

    tris = [[0, v(0, j + 1), v(0, j)] for j in range(n_phi)]
    for i in range(m - 1):
        for j in range(n_phi):
            tris += [[v(i, j), v(i, j + 1), v(i + 1, j)], [v(i, j + 1), v(i + 1, j + 1),
                                                           v(i + 1, j)]]
    tris += [[v(m - 1, j), v(m - 1, j + 1), top] for j in range(n_phi)]
    q, _ = np.linalg.qr(np.random.default_rng(2).normal(size=(3, 3)))
    return x @ q.T + [0.3, -0.2, 0.1], np.array(tris)


@pytest.mark.parametrize("rn", [0.03, 0.08, 0.2])
def test_neck_at_the_rim_of_a_meshed_stomatocyte(rn):
    """With the cells, the neck is found about the rim's axis even when it is narrower than the
    bins (~0.1 here, where the axis-crossing test of the point method would call it closed)."""
    x, tris = _revolve_mesh(_stomatocyte(rn, rt=0.12, zc=0.5, zi=0.1, m=40, m_neck=10))
    out = analysis.neck_radius(x, tris)
    assert out is not None
    # nodes sit on rings of 48: their least distance to the axis is rn up to the profile's
    # sampling of the tube (12 points on a half circle of radius 0.12)
    assert out["r_neck"] == pytest.approx(rn, abs=0.01)
    assert rn < out["r_mouth"] < rn + 0.12
    assert analysis.neck_radius(x, tris[:, ::-1])["r_neck"] == pytest.approx(out["r_neck"])


def test_rim_loops_tell_one_invagination_from_two():
    """One loop for the stomatocyte (in either orientation), none for a sphere, and more than one
    for a capsule invaginated from both ends (inner sheets that do not enclose the centroid)."""
    x, tris = _revolve_mesh(_stomatocyte(0.08, rt=0.12, zc=0.5, zi=0.1, m=40, m_neck=10))
    assert analysis.rim_loops(x, tris) == analysis.rim_loops(x, tris[:, ::-1]) == 1
    t = np.linspace(0, np.pi, 40)
    assert analysis.rim_loops(*_revolve_mesh(np.column_stack([np.sin(t), np.cos(t)]))) == 0
    half = _stomatocyte(0.08, rt=0.12, zc=0.5, zi=0.1, m=40, m_neck=10)[::-1]
    half = half[half[:, 1] >= 0]  # inner pole, inner sphere, neck, outer sheet to the equator
    top = half + [0.0, 0.7]
    capsule = np.vstack([top, (top * [1.0, -1.0])[::-1]])
    assert analysis.rim_loops(*_revolve_mesh(capsule)) >= 2


def test_no_neck_on_a_meshed_sphere_and_the_rim_of_an_open_cup():
    t = np.linspace(0, np.pi, 40)
    x, tris = _revolve_mesh(np.column_stack([np.sin(t), np.cos(t)]))
    assert analysis.neck_radius(x, tris) is None  # no face turns toward the centroid
    # an open cup: outer cap from the bottom pole to the rim, inner cap back to its pole; the
    # axis crosses the inner bottom, so there is no neck below the rim: the rim is reported
    tt = np.linspace(np.pi, np.arcsin(0.6), 40)
    t2 = np.linspace(np.arcsin(0.6 / 0.8), np.pi, 40)
    cup = np.vstack([np.column_stack([np.sin(tt), np.cos(tt)]),
                     np.column_stack([0.8 * np.sin(t2), 0.8 * np.cos(t2) + 0.3])])
    x, tris = _revolve_mesh(cup)
    out = analysis.neck_radius(x, tris)
    assert out is not None and 0.45 < out["r_neck"] <= out["r_mouth"] + 0.05


def test_a_resumed_run_restores_the_neck_series_of_its_frames(tmp_path):
    """After a resume (every remesh is one) time.stop_at_neck sees the frames already written."""
    from mpi4py import MPI

    from membrane_fem import checkpoint
    from membrane_fem import scene as sc
    from membrane_fem.output import prepare_folder
    from membrane_fem.simulation import Simulation

    s = sc.load("relax", {"mesh.vertices": 200, "time.dt": 1e-3, "time.t_end": 0.006,
                          "output.every": 2, "time.stop_at_neck": True})
    out = prepare_folder(MPI.COMM_WORLD, tmp_path / "run", False)
    first = Simulation(s)
    first.run(out, progress=False)
    assert len(first.state.necks["t"]) == 4  # frames at steps 0, 2, 4, 6; a sphere has no neck
    ck = checkpoint.read(out, MPI.COMM_WORLD)
    again = Simulation(dict(s), resume=ck)
    again._restore_necks(out, int(ck["frames"]))
    assert again.state.necks["t"] == pytest.approx(first.state.necks["t"])
    assert np.all(np.isnan(again.state.necks["r_neck"])) and again.state.t_contact is None


@pytest.mark.parametrize("rn", [0.08, 0.2])
def test_surface_neck_does_not_depend_on_the_mesh(rn):
    """The same stomatocyte, remeshed isotropically (gpytoolbox's Botsch-Kobbelt remesher, the
    one ``mesh.remesh_quality`` uses) at two resolutions and in two orientations, so no ring of
    nodes sits at the throat: the surface method recovers rn up to the chord error of flat
    triangles around a channel of radius rn (<= h^2 / (8 rn), here 0.002-0.006) on every mesh,
    and two meshes of one resolution agree to a tenth of their edge. The nodes method misses
    by 0.002-0.056 on the same meshes, or finds no near-planar rim."""
    gpytoolbox = pytest.importorskip("gpytoolbox")
    x, tris = _revolve_mesh(_stomatocyte(rn, rt=0.12, zc=0.5, zi=0.1, m=80, m_neck=30),
                            n_phi=96)
    for h in (0.09, 0.06):
        found = []
        for seed in (0, 1):
            q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
            v, f = gpytoolbox.remesh_botsch(x @ q.T, tris.astype(np.int32), i=10, h=h,
                                            project=True)
            corners = v[f]
            hbar = float(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).mean())
            out = analysis.neck_radius(v, f)
            assert out is not None
            assert abs(out["r_neck"] - rn) <= 1.5 * hbar ** 2 / (8 * rn) + 1e-3, (h, seed, out)
            assert out["r_neck"] < out["r_mouth"] < rn + 0.12
            found.append(out["r_neck"])
        assert abs(found[0] - found[1]) < 0.1 * hbar, (h, found)
    with pytest.raises(ValueError, match="method must be"):
        analysis.neck_radius(v, f, method="rim")
