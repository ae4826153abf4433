"""Remeshing (membrane_fem/remesh.py): the new mesh lies on the old curved surface, converges
like P2 interpolation, keeps E_b, and a run remeshes and goes on (also on two ranks)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from test_cli import _cli, _rows
from test_mpi import _mpiexec
from test_shapes_vtk import assert_series

from membrane_fem.remesh import area_volume, inverted, remesh, split_p2
from membrane_fem.remeshing import remesh_checkpoint
from meshes.check import MeshError, check_closed_oriented
from meshes.sphere import sphere_arrays

AXES = np.array([1.0, 0.8, 0.6])  # an ellipsoid: curvature varies over the surface


def _ellipsoid_error(x: np.ndarray) -> np.ndarray:
    """|level set - 1| of points, to first order their distance to the exact ellipsoid (x R)."""
    return np.abs(np.sqrt(np.sum((x / AXES) ** 2, axis=1)) - 1.0)


def test_remeshed_sphere_is_closed_on_the_surface_and_equilateral():
    x, cells = sphere_arrays(800, 2)
    r = remesh(x, cells)
    verts = np.unique(r.cells[:, :3])
    assert len(verts) == r.vertices_after and abs(r.vertices_after / r.vertices_before - 1) < 0.1
    check_closed_oriented(r.x[: r.vertices_after], r.cells[:, :3])  # vertices come first
    check_closed_oriented(r.x, split_p2(r.cells))  # the edge nodes are wired consistently too
    # every node (vertex and edge node) lies on the old P2 sphere: its error is P2's, ~h^3
    assert np.abs(np.linalg.norm(r.x, axis=1) - 1.0).max() < 3e-5
    assert r.quality_before < 0.75 and r.quality_after > 0.85
    assert r.straightened == 0 and not inverted(r.x, r.cells).any()
    assert r.intersections_before == r.intersections_after == 0
    assert r.area_after == pytest.approx(4 * np.pi, rel=2e-5)
    assert r.volume_after == pytest.approx(4 * np.pi / 3, rel=2e-5)
    assert (r.area_after, r.volume_after) == pytest.approx(area_volume(r.x, r.cells))


def test_remesh_error_converges_like_p2_interpolation():
    """On an ellipsoid the remeshed nodes inherit the old P2 surface's geometric error (O(h^3)
    or better) and add none of lower order: the max node error falls at rate >= 3 in h over the
    finest levels (measured 3.9: the gmsh meshes' near-symmetric cells superconverge)."""
    hs, errs = [], []
    for n in (400, 1600, 6400):
        x, cells = sphere_arrays(n, 2)
        x = x * AXES  # old nodes exactly on the ellipsoid, curved cells in between
        r = remesh(x, cells)
        hs.append(r.h)
        errs.append(_ellipsoid_error(r.x).max())
    slope = np.polyfit(np.log(hs[-2:]), np.log(errs[-2:]), 1)[0]
    assert 2.7 < slope < 4.6, (hs, errs)  # a lift through the flat triangles would give 2
    assert errs[-1] < 1e-6


def test_remesh_keeps_the_bending_energy_of_a_smooth_shape():
    from mpi4py import MPI

    from membrane_fem.geometry import create_surface_mesh
    from membrane_fem.shape import shape_quantities

    x, cells = sphere_arrays(800, 2)
    x = x * AXES
    r = remesh(x, cells)
    old = shape_quantities(create_surface_mesh(MPI.COMM_SELF, x, cells, 2))
    new = shape_quantities(create_surface_mesh(MPI.COMM_SELF, r.x, r.cells, 2))
    # the two meshes' own discretisation errors of E_b differ at ~1e-4
    assert new["E_b"] == pytest.approx(old["E_b"], rel=1e-3)
    assert new["area"] == pytest.approx(old["area"], rel=1e-4)


def test_remesh_checkpoint_replaces_the_shape_and_keeps_the_state(tmp_path):
    from mpi4py import MPI

    x, cells = sphere_arrays(200, 2)
    np.savez(tmp_path / "checkpoint.npz", x=x, cells=cells, step=np.asarray(7),
             t=np.asarray(0.25), area0=np.asarray(12.5))
    (tmp_path / "meta.json").write_text("{}")
    r = remesh_checkpoint(tmp_path, MPI.COMM_SELF)
    with np.load(tmp_path / "checkpoint.npz") as z:
        assert int(z["step"]) == 7 and float(z["area0"]) == 12.5 and int(z["remeshes"]) == 1
        assert np.array_equal(z["cells"], r.cells)
    with np.load(tmp_path / "checkpoint.pre_remesh.npz") as z:
        assert np.array_equal(z["cells"], cells)
    rec = json.loads((tmp_path / "meta.json").read_text())["remeshes"]
    assert len(rec) == 1 and rec[0]["step"] == 7 and rec[0]["quality_after"] > 0.85


REMESH_RUN = ["run", "collapse_reference", "--set", "mesh.vertices=200",
              "--set", "contact.enabled=false",
              "--set", "mesh.remesh_quality=0.6", "--set", "time.t_end=0.01",
              "--set", "output.every=5", "--no-progress"]


def test_run_remeshes_below_the_quality_threshold_and_goes_on(tmp_path):
    """The 200-vertex gmsh sphere (q = 0.56) is remeshed at step 0 and the run continues in the
    same folder: one time series and one shape series, the quality restored."""
    r = _cli(*REMESH_RUN, "--out", str(tmp_path / "a"))
    assert r.returncode == 0, r.stderr
    assert "remesh 1 at step 0" in r.stderr
    rows = _rows(tmp_path / "a" / "timeseries.csv")
    assert [int(row["step"]) for row in rows] == list(range(len(rows)))
    assert rows[0]["min_quality"] < 0.6 and min(row["min_quality"] for row in rows[1:]) > 0.85
    # the area is the run's A0 throughout (the remesh changed it by ~1e-4, the feedback returns it)
    assert max(abs(row["area_drift"]) for row in rows) < 2e-4
    meta = json.loads((tmp_path / "a" / "meta.json").read_text())
    assert len(meta["remeshes"]) == 1
    grids = assert_series(tmp_path / "a")  # one shape series over both meshes
    assert grids[0].n_points != grids[1].n_points  # frame 0 before the remesh, 1 after
    status = json.loads((tmp_path / "a" / "status.json").read_text())
    assert status["status"] == "finished"
    # the wall time carries over the remesh restart: the checkpoint the remesh started from holds
    # the first segment's, and the run's total includes it
    with np.load(tmp_path / "a" / "checkpoint.pre_remesh.npz") as ck:
        assert 0.0 < float(ck["wall"]) <= status["wall_seconds"]


def test_remesh_quality_is_validated(tmp_path):
    r = _cli(*REMESH_RUN[:-1], "--set", "mesh.remesh_quality=0.9", "--out", str(tmp_path / "b"))
    assert r.returncode == 2 and "mesh.remesh_quality" in r.stderr


def test_remeshing_needs_no_checkpoints(tmp_path):
    """The remesh happens in memory: without checkpoints the run remeshes all the same."""
    out = tmp_path / "c"
    r = _cli(*REMESH_RUN, "--set", "output.checkpoints=false", "--out", str(out))
    assert r.returncode == 0, r.stderr
    status = json.loads((out / "status.json").read_text())
    assert status["remeshes"] >= 1 and not (out / "checkpoint.npz").exists()


@pytest.mark.skipif(_mpiexec() is None, reason="no mpiexec next to the interpreter or on PATH")
def test_remeshed_run_independent_of_partition(tmp_path):
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    cmd = [_mpiexec(), "-n", "2", sys.executable, "-m", "membrane_fem.cli", *REMESH_RUN,
           "--out", str(tmp_path / "p")]
    r2 = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert r2.returncode == 0, r2.stderr
    r1 = _cli(*REMESH_RUN, "--out", str(tmp_path / "s"))
    assert r1.returncode == 0, r1.stderr
    a, b = _rows(tmp_path / "s" / "timeseries.csv"), _rows(tmp_path / "p" / "timeseries.csv")
    assert len(a) == len(b)
    for key in ("area", "volume", "E_b", "D", "min_quality"):
        x, y = np.array([r[key] for r in a]), np.array([r[key] for r in b])
        assert np.abs(x - y).max() <= 1e-8 * np.abs(x).max(), key


def test_inversion_test_matches_the_runs_and_sees_a_folded_cell():
    """``inverted`` (the numpy test the remesh uses to straighten edges) flags a cell whose edge
    node is pushed past the opposite corner, and nothing on the sphere."""
    x, cells = sphere_arrays(200, 2)
    assert not inverted(x, cells).any()
    c = cells[0]
    x = x.copy()
    x[c[3]] = x[c[0]] + 1.5 * (x[c[0]] - 0.5 * (x[c[1]] + x[c[2]]))  # edge 12's node beyond 0
    assert inverted(x, cells)[0]


def test_remesh_tries_other_edge_lengths_until_no_edge_is_straight(monkeypatch):
    """A straight P2 edge is a kink: remesh retries at the H_SCALES lengths until one needs none,
    else keeps the first with the fewest; a length that fails is skipped."""
    import dataclasses

    from membrane_fem import remesh as rm

    x, cells = sphere_arrays(412, 2)
    real = rm._remesh_once(x, cells, 0.2, 10)
    calls = []

    def fake(counts):
        def once(x, cells, h, iterations):
            calls.append(round(h / 0.2, 2))
            n = counts[len(calls) - 1]
            if n is None:
                raise MeshError("not closed")
            return dataclasses.replace(real, h=h, straightened=n)
        return once

    monkeypatch.setattr(rm, "_remesh_once", fake([3, None, 0, 2, 0]))
    r = rm.remesh(x, cells, h=0.2)
    assert (r.straightened, calls) == (0, [1.0, 0.97, 1.03])
    assert r.h == pytest.approx(0.206)
    calls.clear()
    monkeypatch.setattr(rm, "_remesh_once", fake([3, 2, 5, 2, 4]))
    r = rm.remesh(x, cells, h=0.2)
    assert (r.straightened, r.h, len(calls)) == (2, pytest.approx(0.194), 5)
    calls.clear()
    monkeypatch.setattr(rm, "_remesh_once", fake([None] * 5))
    with pytest.raises(MeshError, match="not closed"):
        rm.remesh(x, cells, h=0.2)
