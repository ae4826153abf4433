"""Resuming a run folder: the stored scene with the changes a resume may make, its checkpoint,
and whether there is anything left to do (used by ``membrane-fem run --resume`` and
:func:`membrane_fem.resume_run`); :func:`rewind`, a copy of a run folder that resumes from one
of its written frames."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from membrane_fem import checkpoint
from membrane_fem import scene as sc
from membrane_fem.log import get_logger

log = get_logger()

#: Keys a resume may change: extending the run, how its mesh is kept and how its steps are
#: chosen from now on (stops, remeshing, redistribution, the error control's tolerance; 0: the
#: nominal step under the move limit; the nominal step itself), the contact quadrature's
#: subdivision depth and taper; nothing that alters its past.
#: meta.json records each resume.
RESUMABLE = ("time.t_end", "time.max_steps", "time.dt_check", "time.stop_at_neck",
             "time.stop_at_contact", "time.tolerance", "time.hold_contact", "time.stall_steps",
             "time.dt", "time.dt_min", "time.dt_max", "mesh.remesh_quality", "mesh.remesh_edge",
             "mesh.redistribute", "mesh.redistribute_strength", "mesh.redistribute_energy",
             "contact.taper", "contact.depth", "time.stop_at_intersection")


def load_resume(folder: str | Path, overrides: dict[str, Any] | None = None,
                scene_source: str | Path | None = None, comm: MPI.Comm = MPI.COMM_WORLD
                ) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """The stored scene (with ``overrides`` of :data:`RESUMABLE` keys) and the checkpoint of
    the run in ``folder``; None when a resume would add nothing (said in the log, nothing
    written). ``scene_source``, if given, must match the run. The changed keys are written to
    the folder's ``scene.toml`` (the run's settings from then on).

    Raises:
        SceneError: Not a run folder, a key a resume may not change, or a scene that does not
            match. CheckpointError: No readable checkpoint.
    """
    folder = Path(folder)
    overrides = dict(overrides or {})
    stored_path = folder / "scene.toml"
    if not stored_path.is_file():
        raise sc.SceneError(f"--resume {folder}: no scene.toml there (not a run folder)")
    bad = sorted(set(overrides) - set(RESUMABLE))
    if bad:
        raise sc.SceneError(f"--resume may only change {', '.join(RESUMABLE)}; got "
                            f"{', '.join(bad)}")
    scene = sc.load(stored_path, overrides)
    if scene_source is not None:
        given = sc.load(scene_source)
        differ = [k for k, v in given.items()
                  if k not in RESUMABLE and v != scene[k]
                  and not (v in (0, 0.0) and sc.KEYS[k].default in (0, 0.0))]
        if differ:
            raise sc.SceneError(
                f"scene {scene_source} does not match the run in {folder}: "
                + ", ".join(f"{k} = {given[k]!r} (run: {scene[k]!r})" for k in differ))
    ck = checkpoint.read(folder, comm)
    done = nothing_to_do(folder, scene, ck)
    if done:
        log.info("nothing to do: %s; the folder is unchanged", done)
        return None
    if overrides and comm.rank == 0:  # the run's settings from now on (meta.json: the history)
        stored_path.write_text(sc.dumps(scene))
    return scene, ck


def nothing_to_do(folder: Path, scene: dict, ck: dict) -> str | None:
    """Why a resume of the run in ``folder`` would add nothing (``None``: it would)."""
    t, t_end = float(ck["t"]), float(scene["time.t_end"])
    if t >= t_end - 1e-9 * float(scene["time.dt"]):
        return (f"the run in {folder} has reached time.t_end = {t_end:g}; extend it with "
                "--set time.t_end=...")
    status_path = folder / "status.json"
    status = json.loads(status_path.read_text()) if status_path.is_file() else {}
    if status.get("status") == "finished":
        for key, flag in (("time.stop_at_contact", "stopped_at_contact"),
                          ("time.stop_at_neck", "stopped_at_neck")):
            if status.get(flag) and scene[key] and status.get("steps") == int(ck["step"]):
                return (f"the run in {folder} ended at {key} (t = {t:.6g}); resume with "
                        f"--set {key}=false to go on")
    return None


def rewind(folder: str | Path, frame: int, out: str | Path) -> Path:
    """A copy of the run in ``folder`` in ``out`` (a new folder) whose checkpoint is the shape of
    written frame ``frame`` (``frames/NNNN.npz``), so that ``--resume out`` goes on from there,
    e.g. from before a frame that intersects itself, with other resumable settings. The time
    series, frames and profile are cut there by the resume. The scheme's history is not in a
    frame, so a bdf2 run restarts with a start step (an Euler run continues as it went); the
    counters of solves and rejected steps are those of the frame's row in profile.csv, the
    remeshes those recorded before it in meta.json, the others those of the last checkpoint.

    Raises:
        FileExistsError: ``out`` exists. FileNotFoundError: no such frame or checkpoint.
    """
    folder, out = Path(folder), Path(out)
    if out.exists():
        raise FileExistsError(f"{out} exists; rewind writes a new folder")
    src = folder / "frames" / f"{frame:04d}.npz"
    if not src.is_file():
        raise FileNotFoundError(f"{src}: no such frame (output.snapshots writes them)")
    with np.load(src) as f:
        x, cells, step, t = f["x"], f["cells"], int(f["step"]), float(f["t"])
    with np.load(folder / checkpoint.NAME) as z:
        ck = {k: z[k] for k in z.files if not k.startswith(checkpoint.HISTORY)}
    meta = json.loads((folder / "meta.json").read_text()) if (folder / "meta.json").is_file() \
        else {}
    if "remeshes" in meta:  # the frame's mesh: the remeshes before it
        meta["remeshes"] = [r for r in meta["remeshes"] if r["step"] < step]
        ck["remeshes"] = len(meta["remeshes"])
    with open(folder / "timeseries.csv") as fh:
        rows = [r for r in csv.DictReader(fh)]
    nrows = sum(1 for r in rows if int(float(r["step"])) <= step)
    nxt = [float(r["dt"]) for r in rows if int(float(r["step"])) == step + 1]
    with open(folder / "frames.csv") as fh:
        crossings = [int(r["self_intersections"]) for r in csv.DictReader(fh)
                     if int(r["frame"]) <= frame]
    ck.update(x=x, cells=cells, step=step, t=t, rows=nrows, frames=frame + 1,
              dt_trial=nxt[0] if nxt else float(ck["dt_trial"]),
              max_intersections=max(crossings, default=0))
    prof = folder / "profile.csv"
    if prof.is_file():
        with open(prof) as fh:
            at = [r for r in csv.DictReader(fh) if int(float(r["step"])) == step]
        if at:
            ck.update(wall=float(at[-1]["wall"]), solves=int(float(at[-1]["solves"])),
                      steps_rejected=int(float(at[-1]["steps_rejected"])))
    shutil.copytree(folder, out, ignore=shutil.ignore_patterns(checkpoint.NAME, "*.tmp",
                                                               "checkpoint.pre_remesh.npz"))
    checkpoint.save(out, ck)
    (out / "status.json").write_text(json.dumps(
        {"status": "interrupted", "step": step, "t": t, "checkpoint_step": step,
         "checkpoint_t": t, "rows": nrows}, indent=2) + "\n")
    meta.setdefault("rewinds", []).append({"from": str(folder), "frame": frame, "step": step,
                                           "t": t})
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    log.info("rewound %s to frame %d (step %d, t = %.6g) in %s; go on with --resume %s",
             folder, frame, step, t, out, out)
    return out
