"""Self-contact in a run: a Gamma = 1 collapse holds with contact and crosses itself without."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from test_cli import _cli, _rows

SMALL = ["--set", "mesh.vertices=412", "--set", "time.t_end=0.07", "--set", "output.every=5",
         "--set", "contact.cutoff=0", "--no-progress"]


def _frames(path):
    with open(path / "frames.csv") as f:
        return [{k: (v if k == "shapes_file" else float(v)) for k, v in r.items()}
                for r in csv.DictReader(f)]


def _collapse(tmp_path_factory, name: str, args: list[str]):
    out = tmp_path_factory.mktemp("contact") / name
    r = _cli("run", "collapse_reference", "--out", str(out), *args)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def contact_run(tmp_path_factory):
    """The 412-vertex collapse to t = 0.07 with (explicit) contact."""
    return _collapse(tmp_path_factory, "on", SMALL)


def test_collapse_with_and_without_contact(tmp_path, contact_run):
    """412 vertices to t = 0.07: contact engages (faces flagged, E_c > 0) and no written frame
    intersects itself; the same run without contact passes through itself."""
    on, off = contact_run, tmp_path / "off"
    rows = _rows(on / "timeseries.csv")
    flagged = [row for row in rows if row["contact_flagged"] > 0]
    assert flagged and flagged[0]["t"] < 0.06
    assert max(row["E_c"] for row in rows) > 1.0
    frames = _frames(on)
    assert len(frames) > 10 and all(f["self_intersections"] == 0 for f in frames)
    assert json.loads((on / "status.json").read_text())["max_self_intersections"] == 0
    snap = np.load(on / "frames" / f"{len(frames) - 1:04d}.npz")
    assert snap["x"].shape[1] == 3 and snap["cells"].shape[1] == 6
    # the contact force's power is in the budget: dE_c = -<f_c, v> is nonzero once in contact
    assert any(abs(row["dE_c"]) > 0 for row in flagged)
    # the area-drift feedback holds the total area (3.7% drift without it, measured)
    assert max(abs(row["area_drift"]) for row in rows) < 3e-3

    r = _cli("run", "collapse_reference", "--out", str(off), *SMALL,
             "--set", "contact.enabled=false")
    assert r.returncode == 0, r.stderr
    assert max(f["self_intersections"] for f in _frames(off)) > 0


SHORT_IMPLICIT = [*(a if a != "time.t_end=0.07" else "time.t_end=0.05" for a in SMALL),
                  "--set", "contact.implicit=true"]


@pytest.fixture(scope="module")
def implicit_run(tmp_path_factory):
    """The 412-vertex collapse to t = 0.05 with linearly implicit contact (fresh LU)."""
    return _collapse(tmp_path_factory, "imp", SHORT_IMPLICIT)


def test_implicit_contact_same_before_contact_and_holds_after(implicit_run, contact_run):
    """contact.implicit: identical to the explicit load until facing sheets appear (no stiffness
    is added to an uncontacted shape), then through first contact without self-intersection."""
    imp = implicit_run
    a = [row for row in _rows(contact_run / "timeseries.csv") if row["t"] <= 0.05 + 1e-12]
    b = _rows(imp / "timeseries.csv")
    first = next(i for i, row in enumerate(a) if row["contact_flagged"] > 0)
    same = [all(abs(x[k] - y[k]) <= 1e-10 * max(abs(x[k]), 1.0)
                for k in ("t", "E_b", "E_c", "D", "max_speed")) for x, y in zip(a, b, strict=False)]
    # facing pairs enter the cutoff (and the stiffness begins) one step before faces are flagged
    assert all(same[: first - 1]) and first > 20
    assert any(row["contact_flagged"] > 0 for row in b) and b[-1]["t"] == pytest.approx(0.05)
    assert all(f["self_intersections"] == 0 for f in _frames(imp))
    # the applied load includes -dt H v: the budget stays closed as well as the explicit one's
    res = [abs(row["residual"]) / row["D"] for row in b[first:]]
    ref = [abs(row["residual"]) / row["D"] for row in a[first:]]
    assert max(res) < 1.5 * max(ref)


@pytest.mark.slow
def test_paper_mesh_collapse_never_intersects(tmp_path):
    """The shipped collapse scene (Gamma = 1, 3230 vertices): through first contact into
    smoothing (E_b falling), no self-intersection at any written frame."""
    out = tmp_path / "collapse"
    r = _cli("run", "collapse_reference", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    rows = _rows(out / "timeseries.csv")
    first = next(i for i, row in enumerate(rows) if row["contact_flagged"] > 0)
    assert any(row["dE_b"] < 0 for row in rows[first:])
    assert all(f["self_intersections"] == 0 for f in _frames(out))


def test_stop_at_contact_ends_at_first_flag(tmp_path, contact_run):
    """time.stop_at_contact: the run is the contact run up to its first flagged row (t_b), which
    is its last row; the status says finished and why."""
    out = tmp_path / "tb"
    r = _cli("run", "collapse_reference", "--out", str(out), *SMALL,
             "--set", "time.stop_at_contact=true")
    assert r.returncode == 0, r.stderr
    a = _rows(contact_run / "timeseries.csv")
    b = _rows(out / "timeseries.csv")
    first = next(i for i, row in enumerate(a) if row["contact_flagged"] > 0)
    assert len(b) == first + 1 and b[-1]["contact_flagged"] > 0
    assert all(row["contact_flagged"] == 0 for row in b[:-1])
    assert all(abs(x["E_b"] - y["E_b"]) <= 1e-10 * abs(x["E_b"])
               for x, y in zip(a, b, strict=False))
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "finished" and status["stopped_at_contact"] is True
    assert status["t_end"] == pytest.approx(b[-1]["t"]) and b[-1]["t"] < 0.07
    # a resume may lift the stop (it changes only the future): the run goes on from t_b and
    # follows the uninterrupted contact run
    r = _cli("run", "--resume", str(out), "--set", "time.stop_at_contact=false", "--no-progress")
    assert r.returncode == 0, r.stderr
    c = _rows(out / "timeseries.csv")
    assert [row["step"] for row in c] == [row["step"] for row in a]
    assert max(abs(x["E_b"] / y["E_b"] - 1.0) for x, y in zip(a, c, strict=True)) < 1e-6
    assert json.loads((out / "status.json").read_text())["stopped_at_contact"] is False


@pytest.mark.parametrize("linear,rtol", [("lagged", 1e-7), ("iterative", 1e-8)])
def test_reused_solver_with_contact_stiffness_matches_direct(tmp_path, implicit_run, linear,
                                                             rtol):
    """Implicit contact through first contact with a factorisation (lagged) or a block
    preconditioner (iterative) built from A + dt H and reused: the Krylov solves apply A + dt H
    as a sum (assembled only to be factorised or to build the preconditioner) and follow the
    fresh-LU trajectory."""
    out = tmp_path / linear
    r = _cli("run", "collapse_reference", "--out", str(out), *SHORT_IMPLICIT,
             "--set", f"solver.linear={linear}")
    assert r.returncode == 0, r.stderr
    ref, got = _rows(implicit_run / "timeseries.csv"), _rows(out / "timeseries.csv")
    assert sum(row["contact_flagged"] > 0 for row in ref) > 5, "the run must reach contact"
    assert [row["step"] for row in ref] == [row["step"] for row in got]
    for key in ("E_b", "E_c", "D", "max_speed"):
        x = np.array([row[key] for row in ref])
        y = np.array([row[key] for row in got])
        assert np.abs(x - y).max() <= rtol * np.abs(x).max(), key
    st = json.loads((out / "status.json").read_text())["linear_solver"]
    assert st["factorisations"] < st["solves"], st
    assert st["unassembled_sum_solves"] > 0, st  # Krylov on A + dt H as a sum
