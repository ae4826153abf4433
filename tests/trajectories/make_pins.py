"""Pinned trajectories of representative runs: the generator (run it to write the pins).

    ./mf python tests/trajectories/make_pins.py            # every case
    ./mf python tests/trajectories/make_pins.py growth     # only the named case(s)

**What the pins are.** Each ``tests/trajectories/<case>.json`` describes the trajectory the code
produced when the pin was made: every row and column of ``timeseries.csv`` at full precision,
the ``frames.csv`` rows (without the ``shapes_file`` column, whose format is not behaviour),
the node coordinates ``x`` of the last frame (``frames/NNNN.npz``), the counters of
``status.json`` that record the run's discrete decisions (steps, rejected steps, remeshes, ...)
and the exact CLI arguments used. ``tests/test_trajectories.py`` reruns the same arguments and
requires the same trajectory (1e-12 relative serially, 1e-8 on 2 ranks).

**When to regenerate.** The pins are not expected values of the physics: they are the
reference trajectories, kept so that a change of the code that should not alter behaviour (a
restructuring of the time loop, of the output, of the solver set-up) can be shown not to. They
are regenerated only when a change of behaviour is intended, and that change is explained in the
commit that regenerates them (which cases changed, by how much, why). A failing pin test is never
fixed by regenerating without that explanation.

Each case runs through the real command line (``python -m membrane_fem.cli run ... --no-progress``)
in a temporary folder. Shapes stay on (``output.shapes``): frames, and with them
``frames/NNNN.npz`` and ``frames.csv``, are written only together with the shape series
(``Simulation.run``); the shape files themselves are not pinned.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

#: ``{out}`` stands for the case's run folder. Each case is one or more CLI invocations (a
#: resume continues the first run's folder); the pin is of the folder after the last one.


def new_run(scene: str, **sets: object) -> list[str]:
    """``run SCENE --set k=v ... --no-progress --out {out}`` (keys with ``__`` for ``.``)."""
    args = ["run", scene]
    for key, value in sets.items():
        args += ["--set", f"{key.replace('__', '.')}={value}"]
    return [*args, "--no-progress", "--out", "{out}"]


#: The reference configuration each case states in full, whatever the shipped scenes set
#: (they run bdf2 and, for the collapse, error control, implicit contact, lagged LU and mesh
#: maintenance, contact faces subdivided up to twice): first-order Euler steps at the scene's dt,
#: fresh LU, explicit contact on once-subdivided faces.
REFERENCE = {"time__scheme": "euler", "time__tolerance": 0, "time__dt_min": 0}
REFERENCE_COLLAPSE = {**REFERENCE, "contact__implicit": "false", "solver__linear": "lu",
                      "mesh__redistribute": "false", "mesh__redistribute_energy": 0,
                      "mesh__remesh_quality": 0, "contact__depth": 1}
GROWTH = {**REFERENCE, "mesh__vertices": 412, "time__dt": 0.001, "time__t_end": 0.02,
          "output__every": 5}
# Gamma = 1 collapse from white noise on 412 vertices: first contact (contact_flagged > 0) at
# step 39 (t = 0.041), 10 rows in contact by t = 0.045, the step limiter shortening dt from
# step 32 on; the automatic cutoff (0.15 is below this coarse mesh's gap)
COLLAPSE = {**REFERENCE_COLLAPSE, "mesh__vertices": 412, "contact__cutoff": 0,
            "time__t_end": 0.045, "output__every": 10}

CASES: dict[str, dict] = {
    # Gamma = 0, one l = 2 mode decaying (mode_amplitude column), 10 steps
    "relax": {"runs": [new_run("relax", **REFERENCE, mesh__vertices=412, time__t_end=0.02,
                               output__every=5)]},
    # Gamma = 0.5 buckling from white noise, 20 fixed steps
    "growth": {"runs": [new_run("growth", **GROWTH)]},
    # explicit tangent-point contact, active on the last rows
    "collapse_explicit": {"runs": [new_run("collapse", **COLLAPSE)], "expect": ["contact"]},
    # linearly implicit contact with lagged LU factorisations
    "collapse_implicit": {"runs": [new_run("collapse", **{**COLLAPSE, "contact__implicit": "true",
                                                          "solver__linear": "lagged"})],
                          "expect": ["contact"]},
    # the collapse's start under error control (eps = 0.05): 3 rejected steps (retried
    # shorter), dt varying on the controller's geometric grid (step_error column)
    "extrapolated_tol": {"runs": [new_run("collapse", **{**COLLAPSE, "time__t_end": 0.002,
                                                         "output__every": 5,
                                                         "time__scheme": "extrapolated",
                                                         "time__tolerance": 0.05})],
                         "expect": ["rejected", "dt_varies"]},
    # the shipped collapse's scheme on 412 vertices: bdf2 with error control (eps = 0.05),
    # implicit contact, redistribution with the energy gate; resumed half way, so that the
    # scheme's history goes through checkpoint.npz. Fresh LU: lagged LU refactorises on
    # measured times, which moves a trajectory by ~1e-11 from one run to the next
    "bdf2_tol": {"runs": [new_run("collapse", mesh__vertices=412, contact__cutoff=0,
                                  solver__linear="lu", time__tolerance=0.05,
                                  time__t_end=0.006, output__every=5),
                          ["run", "--resume", "{out}", "--set", "time.t_end=0.012",
                           "--no-progress"]],
                 "expect": ["rejected", "dt_varies"]},
    # the growth run to t = 0.01, then extended by --resume to t = 0.02 (the growth case's end)
    "resume": {"runs": [new_run("growth", **{**GROWTH, "time__t_end": 0.01}),
                        ["run", "--resume", "{out}", "--set", "time.t_end=0.02",
                         "--no-progress"]]},
    # tests/test_remesh.py's REMESH_RUN: the 200-vertex gmsh sphere (q = 0.56) remeshed at step 0
    "remesh": {"runs": [new_run("collapse", **{**REFERENCE_COLLAPSE, "mesh__vertices": 200,
                                               "contact__enabled": "false",
                                               "mesh__remesh_quality": 0.6,
                                               "time__t_end": 0.01, "output__every": 5})],
               "expect": ["remesh"]},
    # a remesh in the middle of a run, in contact: the collapse's quality falls below 0.52 at
    # step 51 (413 -> 386 vertices), the run resumes on the new mesh
    "remesh_contact": {"runs": [new_run("collapse", **{**COLLAPSE, "time__t_end": 0.05,
                                                       "mesh__remesh_quality": 0.52})],
                       "expect": ["remesh", "contact"]},
    # tangential redistribution with the energy gate, and the power spectrum columns, on the
    # explicit-contact collapse
    "redistribute": {"runs": [new_run("collapse", **{**COLLAPSE, "mesh__redistribute": "true",
                                                     "mesh__redistribute_energy": 0.01,
                                                     "analysis__spectrum_lmax": 4})],
                     "expect": ["contact"]},
}

#: status.json counters stored with a pin (the run's discrete decisions and costs); the test
#: compares those of test_trajectories.STATUS_COMPARED.
STATUS_KEYS = ("steps", "rows", "solves", "max_self_intersections", "redistribution_rejected",
               "redistribution_undone", "extrapolation_rejected", "steps_rejected",
               "steps_unresolved", "stopped_at_contact", "stopped_at_neck", "remeshes")

#: frames.csv columns that are not pinned: the file name format of the shape series.
FRAME_SKIP = ("shapes_file",)


def env() -> dict[str, str]:
    """The environment of a pinned run: one thread for every BLAS (as ./mf sets it)."""
    e = dict(os.environ, PYTHONWARNINGS="ignore")
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        e[var] = "1"
    return e


def mpiexec() -> str | None:
    """The venv's mpiexec (as tests/test_mpi.py finds it)."""
    import shutil

    here = Path(sys.executable).parent / "mpiexec"
    return str(here) if here.exists() else shutil.which("mpiexec")


def command(args: list[str], out: Path, ranks: int = 1) -> list[str]:
    """The full command line of one CLI invocation of a case."""
    cli = [sys.executable, "-m", "membrane_fem.cli",
           *[a.replace("{out}", str(out)) for a in args]]
    if ranks > 1:
        launcher = mpiexec()
        if launcher is None:
            raise RuntimeError("no mpiexec")
        cli = [launcher, "-n", str(ranks), *cli]
    return cli


def run(name: str, out: Path, ranks: int = 1, timeout: float = 600) -> None:
    """Run case ``name`` into the (new) folder ``out``; raise with stderr if a run fails."""
    for args in CASES[name]["runs"]:
        r = subprocess.run(command(args, out, ranks), capture_output=True, text=True,
                           env=env(), cwd=ROOT, timeout=timeout)
        if r.returncode != 0:
            raise RuntimeError(f"{name}: {' '.join(args)} exited {r.returncode}:\n{r.stderr}")


def _number(text: str) -> float | int:
    value = float(text)
    return int(value) if text.lstrip("-").isdigit() else value


def read_csv(path: Path, skip=()) -> dict:
    """A csv file as {"columns": [...], "rows": [[...], ...]} of numbers (ints stay ints)."""
    with open(path) as f:
        reader = csv.reader(f)
        header = next(reader)
        keep = [i for i, c in enumerate(header) if c not in skip]
        rows = [[_number(row[i]) for i in keep] for row in reader]
    return {"columns": [header[i] for i in keep], "rows": rows}


def read_folder(out: Path) -> dict:
    """What a pin holds of a run folder (and what the test reads back to compare)."""
    series = read_csv(out / "timeseries.csv")
    frames = read_csv(out / "frames.csv", skip=FRAME_SKIP)
    last = frames["rows"][-1][frames["columns"].index("frame")]
    with np.load(out / "frames" / f"{last:04d}.npz") as npz:
        x = np.asarray(npz["x"], dtype=float)
        x_step, x_t = int(npz["step"]), float(npz["t"])
    status = json.loads((out / "status.json").read_text())
    return {"timeseries": series, "frames": frames,
            "last_frame": {"frame": int(last), "step": x_step, "t": x_t,
                           "shape": list(x.shape), "x": x.tolist()},
            "status": {k: status[k] for k in STATUS_KEYS if k in status},
            "status_state": status.get("status")}


def column(record: dict, name: str, table: str = "timeseries") -> list:
    cols = record[table]["columns"]
    i = cols.index(name)
    return [row[i] for row in record[table]["rows"]]


def check_purpose(name: str, record: dict) -> list[str]:
    """Why a case does not show what it is there for (empty: it does)."""
    problems = []
    if record["status_state"] != "finished":
        problems.append(f"status {record['status_state']}")
    for what in CASES[name].get("expect", []):
        if what == "contact":
            flagged = column(record, "contact_flagged") if "contact_flagged" in \
                record["timeseries"]["columns"] else []
            if not any(v > 0 for v in flagged):
                problems.append("no row with contact_flagged > 0")
        elif what == "rejected" and not record["status"].get("steps_rejected"):
            problems.append("no rejected step")
        elif what == "dt_varies" and len(set(column(record, "dt")[:-1])) < 3:
            problems.append("dt does not vary")
        elif what == "remesh" and record["status"].get("remeshes", 0) < 1:
            problems.append("no remesh")
    return problems


def _json_floats(obj):
    """NaN and inf as strings (JSON has none): "nan", "inf", "-inf"."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    if isinstance(obj, list):
        return [_json_floats(v) for v in obj]
    if isinstance(obj, dict):
        return {k: _json_floats(v) for k, v in obj.items()}
    return obj


def from_json(obj):
    """Inverse of the NaN/inf encoding of a stored pin."""
    if isinstance(obj, str) and obj in ("nan", "inf", "-inf"):
        return float(obj)
    if isinstance(obj, list):
        return [from_json(v) for v in obj]
    if isinstance(obj, dict):
        return {k: from_json(v) for k, v in obj.items()}
    return obj


def load(name: str) -> dict:
    """A stored pin (floats exactly as written: JSON floats are repr round trips)."""
    return from_json(json.loads((HERE / f"{name}.json").read_text()))


def make(name: str) -> dict:
    with tempfile.TemporaryDirectory(prefix=f"pin_{name}_") as tmp:
        out = Path(tmp) / "run"
        run(name, out)
        record = read_folder(out)
        meta = json.loads((out / "meta.json").read_text())
    problems = check_purpose(name, record)
    if problems:
        raise RuntimeError(f"{name} does not show what it is for: {'; '.join(problems)}")
    pin = {"case": name, "runs": CASES[name]["runs"],
           "made_with": {"git": meta.get("git"), "versions": meta.get("versions")},
           **record}
    (HERE / f"{name}.json").write_text(json.dumps(_json_floats(pin), allow_nan=False,
                                                  separators=(",", ":")) + "\n")
    return pin


def main(names: list[str]) -> None:
    import time

    for name in names or list(CASES):
        if name not in CASES:
            raise SystemExit(f"unknown case {name}; cases: {', '.join(CASES)}")
        tick = time.perf_counter()
        pin = make(name)
        s = pin["status"]
        size = (HERE / f"{name}.json").stat().st_size
        print(f"{name}: {len(pin['timeseries']['rows'])} rows, {len(pin['frames']['rows'])} "
              f"frames, steps_rejected {s.get('steps_rejected')}, remeshes {s.get('remeshes')}, "
              f"{size / 1e3:.0f} kB, {time.perf_counter() - tick:.1f} s", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
