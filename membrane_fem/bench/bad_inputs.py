"""Every bad input we know of run through the CLI; what it says as a Markdown table.

Each case is run for real (a subprocess of ``membrane-fem run``); the table records the exit code
and the first error line. The cases are those of tests/test_cli.py (scene values, meshes, output
folders: :mod:`membrane_fem.testing`) and tests/test_checkpoint.py (resumes), so the table and
the tests cannot drift apart. The table replaces the section between the bad-inputs markers of
a Markdown page.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from membrane_fem.bench.common import replace_section
from membrane_fem.testing import BAD, BAD_MESHES, TINY, mesh_file

BEGIN, END = "<!-- bad-inputs:begin -->", "<!-- bad-inputs:end -->"


def cli(*args: str) -> tuple[int, str]:
    """Exit code and first error line of ``membrane-fem ARGS`` (a subprocess)."""
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    r = subprocess.run([sys.executable, "-m", "membrane_fem.cli", *args], capture_output=True,
                       text=True, env=env, timeout=900)
    lines = [ln for ln in r.stderr.splitlines() if "error" in ln.lower() or "stopped" in ln]
    if not lines:
        lines = r.stderr.strip().splitlines()[-1:] or [""]
    return r.returncode, lines[0].replace("[membrane-fem] ", "")


def cases(tmp: Path):
    """(what, CLI arguments) of every bad input, with the folders they need in ``tmp``."""
    for extra, _ in BAD:
        yield "scene value: `" + " ".join(a for a in extra if a != "--set") + "`", \
            ("run", "relax", "--out", str(tmp / "o"), *TINY, *extra)
    for kind, _ in BAD_MESHES:
        path = mesh_file(tmp, kind)
        yield f"mesh file: {kind} surface", ("run", "relax", "--out", str(tmp / "o"), *TINY,
                                             "--set", f"mesh.file='{path}'")
    yield "unknown scene name", ("run", "nonexistent", "--out", str(tmp / "o"))
    blocker = tmp / "file"
    blocker.write_text("x")
    yield "unwritable output folder", ("run", "relax", "--out", str(blocker / "sub"), *TINY)
    done = tmp / "done"
    code, _ = cli("run", "growth", "--out", str(done), *TINY)
    assert code == 0
    yield "existing output folder (no --overwrite)", ("run", "relax", "--out", str(done), *TINY)
    mine = tmp / "mydata"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    yield "--overwrite of a folder that is not a run", ("run", "relax", "--out", str(mine),
                                                        "--overwrite", *TINY)
    yield "--overwrite of a run with an invalid new scene (the run is kept)", (
        "run", "relax", "--out", str(done), "--overwrite", *TINY,
        "--set", "mesh.file='nosuch.msh'")
    yield "--overwrite of the working directory", ("run", "relax", "--out", ".", "--overwrite",
                                                   *TINY)
    yield "a fixed step too long for the physics (growth, dt = 0.1)", (
        "run", "growth", "--out", str(tmp / "o"), "--set", "time.dt=0.1", "--no-progress")
    yield "a misspelt flag", ("run", "relax", "--out", str(tmp / "o"), "--overwirte", *TINY)
    yield "an option that is neither ours nor PETSc's", ("run", "relax", "--out", str(tmp / "o"),
                                                         "-foo", *TINY)
    yield "--resume with --out elsewhere", ("run", "--resume", str(done), "--out",
                                            str(tmp / "o"), "--set", "time.t_end=0.006")
    yield "--resume of a finished run (nothing to do; exit 0, nothing written)", (
        "run", "--resume", str(done))
    yield "resume with a different scene", ("run", "relax", "--resume", str(done))
    yield "resume changing gamma", ("run", "--resume", str(done), "--set", "gamma=2")
    yield "resume of a folder that is not a run", ("run", "--resume", str(tmp))
    broken = tmp / "broken"
    broken.mkdir()
    (broken / "scene.toml").write_text((done / "scene.toml").read_text())
    (broken / "checkpoint.npz").write_bytes(b"not a checkpoint")
    yield "resume of a torn checkpoint", ("run", "--resume", str(broken))
    yield "explicit bending far above its stability limit", (
        "run", "relax", "--out", str(tmp / "boom"), "--set", "mesh.vertices=412",
        "--set", "bending.implicit=false", "--set", "time.dt=0.01", "--set", "time.t_end=2.0",
        "--no-progress")
    yield "a start-up transient below time.dt_min", (
        "run", "collapse_reference", "--out", str(tmp / "stall"), "--set", "gamma=0.2",
        "--set", "mesh.vertices=412", "--set", "contact.cutoff=0", "--set", "time.dt=0.03",
        "--set", "time.t_end=0.03", "--set", "initial.amplitude=0.01",
        "--set", "time.dt_min=0.003", "--no-progress")


def main(doc: Path) -> None:
    """``scripts/bad_inputs.py``: every case run, the table written into ``doc`` (created with
    only that section if missing)."""
    rows = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for what, case in cases(tmp):
            code, msg = cli(*case)
            msg = msg.replace(str(tmp), "…").replace("|", "\\|")
            rows.append(f"| {what} | {code} | {msg} |")
            print(rows[-1], flush=True)
            out = tmp / "o"
            if out.exists():
                shutil.rmtree(out)
    table = "\n".join(["| input | exit | what the program says |", "| --- | --- | --- |", *rows])
    replace_section(doc, BEGIN, END, table, missing=f"# Robustness\n\n{BEGIN}\n{END}\n",
                    append=f"\n{BEGIN}\n{END}\n")
    print(f"wrote {doc}")
