"""No data lost and no silent wrong answer: the output-folder policy, the accuracy guard, flags
the command line refuses, resumes with nothing to do, and the text files' format."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
from test_cli import TINY, _cli, _rows

from membrane_fem import cli
from membrane_fem import output as mo
from membrane_fem import scene as sc


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("safety") / "run"
    r = _cli("run", "relax", "--out", str(out), *TINY)
    assert r.returncode == 0, r.stderr
    return out


def test_overwrite_refuses_a_folder_that_is_not_a_run(tmp_path):
    mine = tmp_path / "mydata"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    r = _cli("run", "relax", "--out", str(mine), "--overwrite", *TINY)
    assert r.returncode == 2 and "not a membrane-fem run folder" in r.stderr
    assert (mine / "notes.txt").read_text() == "keep me"


def test_overwrite_refuses_a_run_folder_with_foreign_files(finished_run, tmp_path):
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(finished_run, copy)
    (copy / "analysis.ipynb").write_text("{}")
    before = _files(copy)
    r = _cli("run", "relax", "--out", str(copy), "--overwrite", *TINY)
    assert r.returncode == 2 and "analysis.ipynb" in r.stderr
    assert _files(copy) == before


def test_overwrite_keeps_the_old_run_when_the_new_scene_is_invalid(finished_run):
    before = _files(finished_run)
    r = _cli("run", "relax", "--out", str(finished_run), "--overwrite", *TINY,
             "--set", "mesh.file='nosuch.msh'")
    assert r.returncode == 2 and "nosuch.msh" in r.stderr
    assert _files(finished_run) == before


def test_overwrite_never_takes_the_working_directory_or_home(finished_run, monkeypatch):
    r = _cli("run", "relax", "--out", ".", "--overwrite", *TINY, cwd=finished_run)
    assert r.returncode == 2 and "working directory" in r.stderr
    assert (finished_run / "timeseries.csv").is_file()
    monkeypatch.setenv("HOME", str(finished_run))
    assert "home" in mo.folder_refusal(finished_run, overwrite=True)
    monkeypatch.chdir(finished_run / "frames")
    assert "parent" in mo.folder_refusal(finished_run, overwrite=True)


def test_overwrite_replaces_a_run_folder(finished_run, tmp_path):
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(finished_run, copy)
    assert mo.is_run_folder(copy)
    r = _cli("run", "relax", "--out", str(copy), "--overwrite", *TINY,
             "--set", "time.t_end=0.002")
    assert r.returncode == 0, r.stderr
    assert len(_rows(copy / "timeseries.csv")) == 3


def test_python_api_refuses_an_existing_run(finished_run, tmp_path):
    from mpi4py import MPI

    from membrane_fem.simulation import Simulation

    before = _files(finished_run)
    scene = sc.load("relax", {"mesh.vertices": 200, "time.dt": 1e-3, "time.t_end": 2e-3,
                              "output.shapes": False})
    sim = Simulation(scene, MPI.COMM_WORLD)
    with pytest.raises(mo.OutputError, match="--overwrite"):
        sim.run(finished_run, progress=False)
    assert _files(finished_run) == before
    rows = sim.run(tmp_path / "new", progress=False)  # a new folder is created
    assert len(rows) == 3 and len(_rows(tmp_path / "new" / "timeseries.csv")) == 3


def test_too_long_fixed_step_is_refused_with_the_safe_step():
    """The issue's case: growth (Gamma = 0.5) at dt = 0.1 buckled 800x too little with exit 0."""
    with pytest.raises(sc.SceneError, match=r"time.dt <= 0.0102") as e:
        sc.load("growth", {"time.dt": 0.1})
    assert "l = 3" in str(e.value) and "time.tolerance" in str(e.value)
    with pytest.raises(sc.SceneError, match="too long"):
        sc.load("growth", {"time.dt": 1.0, "time.t_end": 2.0})
    # error control chooses its own steps; the escape key runs any step
    sc.load("growth", {"time.dt": 0.1, "time.scheme": "extrapolated", "time.tolerance": 0.05})
    sc.load("growth", {"time.dt": 0.1, "time.dt_check": False})
    for gamma in (0.0, 0.1, 0.5, 1.0, 2.0, 3.0, 10.0):  # the default step always passes
        sc.load({"gamma": gamma, "time": {"t_end": 1.0}})


def test_reference_rate_is_the_fastest_linear_mode():
    from membrane_fem.spectral import growth_rate_theory

    for gamma in (0.5, 1.0, 2.0):
        sigma, l = sc.reference_rate(gamma)
        rates = growth_rate_theory(range(2, 40), gamma)
        assert sigma == pytest.approx(max(rates)) and l == 2 + int(rates.argmax())
    assert sc.reference_rate(0.0) == (sc.SIGMA_FLOOR, 2)


def test_too_long_step_exits_2_before_the_run(tmp_path):
    out = tmp_path / "g"
    r = _cli("run", "growth", "--out", str(out), "--set", "time.dt=0.1", "--no-progress")
    assert r.returncode == 2 and "time.dt <=" in r.stderr and not out.exists()


@pytest.mark.parametrize("flag, says", [
    ("--overwirte", "did you mean --overwrite"),
    ("--out2", "unknown option --out2"),
    ("-overwrite", "PETSc options must start with -mf_"),
])
def test_unknown_flags_are_refused_before_the_run(tmp_path, flag, says):
    out = tmp_path / "o"
    r = _cli("run", "relax", "--out", str(out), flag, *TINY)
    assert r.returncode == 2 and says in r.stderr and not out.exists()


def test_petsc_options_pass():
    known = ["--out", "--overwrite"]
    assert cli.unknown_options(["-mf_stokes_ksp_rtol", "1e-10", "-mf_stokes_ksp_view",
                                "-log_view"], known) is None
    assert cli.unknown_options(["-mf_stokes_pc_factor_shift_amount", "-1"], known) is None
    assert "unrecognised argument stray" in cli.unknown_options(["stray"], known)


def test_resume_refuses_another_out(finished_run, tmp_path):
    r = _cli("run", "--resume", str(finished_run), "--out", str(tmp_path / "x"),
             "--set", "time.t_end=0.006", "--no-progress")
    assert r.returncode == 2 and "drop --out" in r.stderr


def test_resume_with_nothing_to_do_writes_nothing(finished_run):
    before = _files(finished_run)
    r = _cli("run", "--resume", str(finished_run), "--no-progress")
    assert r.returncode == 0 and "nothing to do" in r.stderr and "time.t_end" in r.stderr
    assert _files(finished_run) == before


def test_series_line_endings_and_integer_columns(finished_run, tmp_path):
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(finished_run, copy)
    r = _cli("run", "--resume", str(copy), "--set", "time.t_end=0.006", "--no-progress")
    assert r.returncode == 0, r.stderr
    for name in ("timeseries.csv", "frames.csv"):
        raw = (copy / name).read_bytes()
        assert b"\r" not in raw
    lines = (copy / "timeseries.csv").read_text().splitlines()
    steps = [line.split(",")[0] for line in lines[1:]]
    assert steps == [str(k) for k in range(7)]
    assert json.loads((copy / "status.json").read_text())["status"] == "finished"


def test_large_mesh_is_announced_before_meshing(monkeypatch, caplog):
    from mpi4py import MPI

    from membrane_fem import build as mr
    from meshes.check import MeshError

    def no_meshing(n, order):
        raise MeshError("stopped before meshing")

    monkeypatch.setattr(mr, "sphere_arrays", no_meshing)
    logger = logging.getLogger("membrane_fem")
    monkeypatch.setattr(logger, "propagate", True)
    scene = sc.load("growth", {"mesh.vertices": 2_000_000})
    with caplog.at_level(logging.INFO, logger="membrane_fem"), pytest.raises(MeshError):
        mr.build_mesh(MPI.COMM_WORLD, scene)
    text = caplog.text
    assert "2000000 vertices" in text and "GiB" in text and "may not fit" in text
    seconds, gib = mr.step_cost(50_000)
    assert seconds == pytest.approx(mr.STEP_COST_50K[0]) and gib == pytest.approx(15.7)
    assert mr.step_cost(12_208)[0] == pytest.approx(21.3, rel=0.05)  # the other measured mesh
