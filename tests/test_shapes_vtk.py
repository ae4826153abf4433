"""The shape series: shapes/NNNN.vtu quadratic triangles listed in shapes.pvd, one time series
over a run and its resumes, the same on one and two ranks."""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_cli import TINY, _cli
from test_mpi import _mpiexec

RUN = ["run", "relax", *TINY, "--set", "output.every=2"]


def _frames(out: Path) -> list[dict[str, str]]:
    with open(out / "frames.csv") as f:
        return list(csv.DictReader(f))


def assert_series(out: Path) -> list:
    """shapes.pvd lists exactly the frames of frames.csv with their times (strictly
    increasing), shapes/ holds exactly those files, and each is frames/NNNN.npz's surface as
    quadratic triangles with finite velocity, curvature_vector and tension. Returns the
    frames' grids."""
    import pyvista as pv

    frames = _frames(out)
    reader = pv.get_reader(str(out / "shapes.pvd"))
    times = np.array(reader.time_values)
    assert np.array_equal(times, [float(r["t"]) for r in frames])
    assert np.all(np.diff(times) > 0)
    files = [r["shapes_file"] for r in frames]
    assert files == [f"shapes/{k:04d}.vtu" for k in range(len(frames))]
    assert sorted(str(p.relative_to(out)) for p in (out / "shapes").iterdir()) == files
    grids = []
    for k, name in enumerate(files):
        grid = pv.read(out / name)
        snap = np.load(out / "frames" / f"{k:04d}.npz")
        assert np.array_equal(grid.points, snap["x"])  # the same nodes, the same numbering
        assert set(grid.celltypes) == {pv.CellType.QUADRATIC_TRIANGLE}
        assert np.array_equal(grid.cells_dict[pv.CellType.QUADRATIC_TRIANGLE],
                              snap["cells"][:, [0, 1, 2, 5, 3, 4]])
        for key, shape in (("velocity", (len(snap["x"]), 3)),
                           ("curvature_vector", (len(snap["x"]), 3)),
                           ("tension", (len(snap["x"]),))):
            assert grid.point_data[key].shape == shape and np.all(np.isfinite(grid[key]))
        assert float(grid.field_data["TimeValue"][0]) == float(frames[k]["t"])
        grids.append(grid)
    return grids


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("shapes") / "s"
    r = _cli(*RUN, "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def test_series_reads_back_as_quadratic_triangles(serial):
    grids = assert_series(serial)
    assert len(grids) == 3  # steps 0, 2, 4
    grid = grids[-1]
    x, cells = grid.points, grid.cells_dict[22]
    # VTK's edge nodes 3, 4, 5 lie on the edges 01, 12, 20: each is nearest its own edge's
    # midpoint (a wrong node order puts it at another edge's)
    mids = np.stack([0.5 * (x[cells[:, a]] + x[cells[:, b]]) for a, b in ((0, 1), (1, 2), (2, 0))])
    for k in range(3):
        d = np.linalg.norm(mids - x[cells[:, 3 + k]], axis=2)
        assert np.all(np.argmin(d, axis=0) == k)
    # curved cells: VTK's area of the quadratic triangles is the sphere's to ~1e-3
    assert grid.area == pytest.approx(4 * np.pi, rel=5e-3)
    # relaxing toward the sphere: the curvature vector points inward, |kappa| ~ 2
    kappa = grid["curvature_vector"]
    assert np.median(np.einsum("ij,ij->i", kappa, x)) < 0
    assert np.median(np.linalg.norm(kappa, axis=1)) == pytest.approx(2.0, rel=0.05)
    assert np.abs(grid["velocity"]).max() > 0


def test_node_order_is_dolfinx_perm_vtk_inverse():
    from membrane_fem import _backend  # noqa: F401

    # isort: split

    import dolfinx.cpp.io as cio
    from dolfinx.mesh import CellType

    from membrane_fem.shapes_vtk import VTK_FROM_BASIX

    perm = np.asarray(cio.perm_vtk(CellType.triangle, 6))  # VTK -> dolfinx: dolfinx = vtk[perm]
    assert np.array_equal(VTK_FROM_BASIX, np.argsort(perm))


def test_resume_keeps_one_series_without_stale_frames(tmp_path, serial):
    """A resume keeps the checkpoint's frames, deletes later files (here planted) and lists the
    frames it writes in the same shapes.pvd."""
    from membrane_fem.shapes_vtk import read_pvd, write_pvd

    out = tmp_path / "more"
    shutil.copytree(serial, out)
    for k in (3, 7):  # frames the checkpoint does not know of
        shutil.copy(out / "shapes" / "0002.vtu", out / "shapes" / f"{k:04d}.vtu")
    write_pvd(out / "shapes.pvd", read_pvd(out / "shapes.pvd") + [(3, 0.0041), (7, 0.5)])
    r = _cli("run", "--resume", str(out), "--set", "time.t_end=0.008", "--no-progress")
    assert r.returncode == 0, r.stderr
    grids = assert_series(out)
    assert [float(r["t"]) for r in _frames(out)] == pytest.approx([0, 0.002, 0.004, 0.006, 0.008])
    assert not np.array_equal(grids[3].points, grids[2].points)


@pytest.mark.skipif(_mpiexec() is None, reason="no mpiexec next to the interpreter or on PATH")
def test_two_ranks_write_the_serial_files(tmp_path, serial):
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    r = subprocess.run([_mpiexec(), "-n", "2", sys.executable, "-m", "membrane_fem.cli", *RUN,
                        "--out", str(tmp_path / "p")], capture_output=True, text=True,
                       env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "2 rank(s)" in r.stderr
    a, b = assert_series(serial), assert_series(tmp_path / "p")
    assert len(a) == len(b)
    for s, p in zip(a, b, strict=True):
        assert np.array_equal(s.cells, p.cells)
        assert np.allclose(s.points, p.points, rtol=0, atol=1e-12)
        for key in ("velocity", "curvature_vector", "tension"):
            scale = np.abs(s[key]).max()
            assert np.abs(s[key] - p[key]).max() <= 1e-8 * scale, key
