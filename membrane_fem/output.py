"""Run output: folder policy, timeseries.csv, frames.csv, scene.toml, meta.json, status.json.

Only rank 0 writes the text files. ``status.json`` says ``running`` while a run is in progress and
``finished`` or ``failed`` (with the cause) at the end, so a partial folder is never mistaken for
a result. The CSV is flushed every row: a crash loses at most the step in progress.
"""

from __future__ import annotations

import csv
import datetime
import json
import math
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from mpi4py import MPI

from membrane_fem.scene import dumps


class OutputError(RuntimeError):
    """The output folder cannot be used."""


#: What a run and the package's commands on it (``plot``, scripts/fig_power.py,
#: scripts/render.py) write into its folder: a folder holding only these (and ``scene.toml``
#: with ``status.json``) is a run folder that ``overwrite`` may replace. Files of a user's own
#: are never deleted.
RUN_ENTRIES = ("scene.toml", "meta.json", "status.json", "timeseries.csv", "frames.csv",
               "frames", "shapes", "shapes.pvd", "checkpoint.npz", "checkpoint.pre_remesh.npz",
               "plot.png", "power_budget.png", "pictures", "budget.csv", "profile.csv")
RUN_PATTERNS = ("*.tmp", "shapes*.bp", ".write_test")


def is_run_folder(folder: Path) -> bool:
    """True when ``folder`` holds a run of this package and nothing else."""
    return (folder / "scene.toml").is_file() and (folder / "status.json").is_file() \
        and not foreign_entries(folder)


def foreign_entries(folder: Path) -> list[str]:
    """Names in ``folder`` that a run does not write."""
    return sorted(p.name for p in folder.iterdir()
                  if p.name not in RUN_ENTRIES and not any(p.match(g) for g in RUN_PATTERNS))


def _protected(out: Path) -> str | None:
    """Why ``out`` may never be replaced: the working directory, a parent of it, home, root."""
    target = out.resolve()
    cwd = Path.cwd().resolve()
    if target == cwd or target in cwd.parents:
        return "it is the working directory or a parent of it"
    if target == Path.home().resolve() or target in Path.home().resolve().parents:
        return "it is the home folder or a parent of it"
    return None


def folder_refusal(out: str | Path, overwrite: bool) -> str | None:
    """Why ``out`` cannot take a new run (``None``: it can). Changes nothing on disk.

    A new or empty folder is always usable; a non-empty one only with ``overwrite`` and only if
    it is a run folder of this package (:func:`is_run_folder`) that is not protected.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        return f"output path {out} exists and is not a folder"
    if not out.is_dir() or not any(out.iterdir()):
        return None
    if not overwrite:
        return (f"output folder {out} exists and is not empty; pass --overwrite to replace a "
                "run folder, or choose a new folder")
    why = _protected(out)
    if why:
        return f"--overwrite refuses {out}: {why}"
    if not ((out / "scene.toml").is_file() and (out / "status.json").is_file()):
        return (f"--overwrite refuses {out}: it is not a membrane-fem run folder (no scene.toml "
                "and status.json); nothing was deleted")
    foreign = foreign_entries(out)
    if foreign:
        return (f"--overwrite refuses {out}: it holds files a run does not write "
                f"({', '.join(foreign[:5])}{', ...' if len(foreign) > 5 else ''}); nothing was "
                "deleted")
    return None


def check_folder(comm: MPI.Comm, out: str | Path, overwrite: bool) -> None:
    """Raise :class:`OutputError` if ``out`` cannot take a new run (nothing is changed)."""
    err = folder_refusal(out, overwrite) if comm.rank == 0 else None
    err = comm.bcast(err, root=0)
    if err:
        raise OutputError(err)


def prepare_folder(comm: MPI.Comm, out: str | Path, overwrite: bool) -> Path:
    """Create ``out`` (rank 0) for a new run; replace it only if it is a run folder and
    ``overwrite`` (:func:`folder_refusal`). Call it after the scene has been validated."""
    out = Path(out)
    err = None
    if comm.rank == 0:
        try:
            err = folder_refusal(out, overwrite)
            if err is None:
                if out.is_dir() and any(out.iterdir()):
                    shutil.rmtree(out)
                out.mkdir(parents=True, exist_ok=True)
                probe = out / ".write_test"
                probe.write_text("ok")
                probe.unlink()
        except OSError as e:
            err = f"cannot write to output folder {out}: {e.strerror or e}"
    err = comm.bcast(err, root=0)
    if err:
        raise OutputError(err)
    return out


def versions() -> dict[str, str]:
    from importlib import metadata

    out = {"python": platform.python_version()}
    for dist in ("membrane-fem", "fenics-dolfinx", "dolfinx-solver-real", "fenics-ufl",
                 "fenics-basix", "fenics-ffcx", "petsc4py", "mpi4py", "numpy", "scipy", "gmsh"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    import dolfinx

    out["dolfinx"] = dolfinx.__version__
    return out


def git_hash() -> str:
    here = Path(__file__).resolve().parent
    try:
        r = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                           text=True, timeout=10)
        if r.returncode == 0:
            dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain"],
                                   capture_output=True, text=True, timeout=10).stdout.strip()
            return r.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.TimeoutExpired):
        pass
    return "unknown"


#: Time-series columns that count things: written as integers.
INTEGER_COLUMNS = ("step", "contact_flagged")


def _cell(column: str, value: float) -> str:
    """One time-series value as text: integers for counts, the shortest exact float else."""
    if column in INTEGER_COLUMNS and math.isfinite(value):
        return str(int(value))
    return repr(float(value))


#: Columns of frames.csv.
FRAME_COLUMNS = ["frame", "step", "t", "self_intersections", "shapes_file"]


def shapes_file(frame: int) -> str:
    """The shape file of frame ``frame``, relative to the run folder (membrane_fem.shapes_vtk)."""
    return f"shapes/{frame:04d}.vtu"


class RunOutput:
    """Writer for one run folder."""

    def __init__(self, comm: MPI.Comm, folder: Path, scene: dict[str, Any], columns: list[str],
                 resume: dict[str, Any] | None = None):
        self.comm = comm
        self.folder = folder
        self.columns = columns
        self._csv = None
        self._writer = None
        self.meta: dict[str, Any] = {}
        self.nrows = 0
        self.nframes = 0
        if resume is not None:
            self._reopen(scene, resume)
            return
        if comm.rank == 0:
            (folder / "scene.toml").write_text(dumps(scene))
            self.meta = {
                "scene": scene.get("name", "scene"),
                "command": " ".join(sys.argv),
                "ranks": comm.size,
                "git": git_hash(),
                "versions": versions(),
                "host": platform.node(),
                "started": datetime.datetime.now().isoformat(timespec="seconds"),
            }
            self._write_json("meta.json", self.meta)
            self.status("running")
            self._csv = open(folder / "timeseries.csv", "w", newline="")
            self._writer = csv.writer(self._csv, lineterminator="\n")
            self._writer.writerow(columns)
            self._csv.flush()
            self._frames = open(folder / "frames.csv", "w", newline="")
            self._frames_writer = csv.writer(self._frames, lineterminator="\n")
            self._frames_writer.writerow(FRAME_COLUMNS)
            self._frames.flush()

    def _reopen(self, scene: dict[str, Any], resume: dict[str, Any]) -> None:
        """Continue a run folder: keep the rows and frames up to the checkpoint, append after."""
        self.nrows, self.nframes = int(resume["rows"]), int(resume["frames"])
        if self.comm.rank != 0:
            return
        for name, keep in (("timeseries.csv", self.nrows), ("frames.csv", self.nframes)):
            path = self.folder / name
            lines = [line + "\n" for line in path.read_text().splitlines()[: 1 + keep]]
            if name == "timeseries.csv":
                lines = self._union_header(lines)
            path.write_text("".join(lines))
        meta_path = self.folder / "meta.json"
        self.meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        self.meta.setdefault("resumed", []).append({
            "step": int(resume["step"]), "t": float(resume["t"]), "ranks": self.comm.size,
            "command": " ".join(sys.argv), "git": git_hash(),  # the code may differ
            "time": datetime.datetime.now().isoformat(timespec="seconds")})
        self._write_json("meta.json", self.meta)
        self.status("running", resumed_at_step=int(resume["step"]))
        self._csv = open(self.folder / "timeseries.csv", "a", newline="")
        self._writer = csv.writer(self._csv, lineterminator="\n")
        self._frames = open(self.folder / "frames.csv", "a", newline="")
        self._frames_writer = csv.writer(self._frames, lineterminator="\n")

    def truncate(self, rows: int, frames: int) -> None:
        """Keep the first ``rows`` rows and ``frames`` frames (a run going back to its last
        checkpoint) and go on appending after them."""
        self.nrows, self.nframes = rows, frames
        if self.comm.rank != 0:
            return
        self._csv.close()
        self._frames.close()
        for name, keep in (("timeseries.csv", rows), ("frames.csv", frames)):
            path = self.folder / name
            path.write_text("".join(line + "\n"
                                    for line in path.read_text().splitlines()[: 1 + keep]))
        self._csv = open(self.folder / "timeseries.csv", "a", newline="")
        self._writer = csv.writer(self._csv, lineterminator="\n")
        self._frames = open(self.folder / "frames.csv", "a", newline="")
        self._frames_writer = csv.writer(self._frames, lineterminator="\n")

    def _union_header(self, lines: list[str]) -> list[str]:
        """A resume that switches on a diagnostic (redistribution, the error control) writes
        more columns than the run had: the header becomes the old one plus the new columns, old
        rows get NaN there, and columns the resumed run no longer writes get NaN from now on."""
        header = next(csv.reader(lines[:1]))
        added = [c for c in self.columns if c not in header]
        self.columns = header + added
        if not added:
            return lines
        pad = "," + ",".join(["nan"] * len(added))
        return ([",".join(self.columns) + "\n"]
                + [line.rstrip("\r\n") + pad + "\n" for line in lines[1:]])

    def frame(self, step: int, t: float, intersections: int) -> None:
        """One written shape frame: its index, step, time, intersection count, shapes file."""
        if self.comm.rank == 0:
            self._frames_writer.writerow([self.nframes, step, repr(float(t)), intersections,
                                          shapes_file(self.nframes)])
            self._frames.flush()
        self.nframes += 1

    def _write_json(self, name: str, data: dict) -> None:
        tmp = self.folder / (name + ".tmp")
        tmp.write_text(json.dumps(data, indent=2) + "\n")
        os.replace(tmp, self.folder / name)

    def row(self, values: dict[str, float]) -> None:
        if self._writer is not None:
            self._writer.writerow([_cell(c, values.get(c, float("nan"))) for c in self.columns])
            self._csv.flush()
        self.nrows += 1

    def status(self, state: str, **info: Any) -> None:
        if self.comm.rank == 0:
            data = {"status": state, "time": datetime.datetime.now().isoformat(timespec="seconds")}
            data.update(info)
            self._write_json("status.json", data)

    def close(self) -> None:
        if self._csv is not None:
            self._csv.close()
            self._frames.close()
            self._csv = None
