"""Command line: ``membrane-fem run SCENE [--set key=value ...] --out DIR``.

Exit codes: 0 finished; 2 bad input (scene, mesh, output folder); 3 the run stopped (failed
solve, non-finite values, inverted element) after writing its last good state.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="membrane-fem", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scene (a TOML file or a shipped scene name)")
    run.add_argument("scene", nargs="?", help="scene file, or relax | growth | collapse "
                     "(with --resume: optional, must match the run)")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scene key (TOML value), repeatable")
    run.add_argument("--out", type=Path, help="output folder")
    run.add_argument("--resume", type=Path, metavar="DIR",
                     help="continue the run in DIR from its last checkpoint (any rank count; "
                          "--set time.t_end=... extends it)")
    run.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    sub.add_parser("scenes", help="list the shipped scenes")
    args, petsc_args = parser.parse_known_args(argv)
    # Anything else must be PETSc options: "-name [value]" pairs (e.g. -mf_stokes_ksp_view).
    if petsc_args and not petsc_args[0].startswith("-"):
        parser.error(f"unrecognised arguments: {' '.join(petsc_args)}")

    from membrane_fem import _backend

    _backend.init_petsc(["membrane-fem", *petsc_args])  # PETSc options, e.g. -mf_stokes_ksp_view
    from mpi4py import MPI

    from membrane_fem import scene as sc
    from membrane_fem.checkpoint import CheckpointError
    from membrane_fem.log import get_logger
    from membrane_fem.output import OutputError, prepare_folder
    from membrane_fem.run import RunFailure, Simulation, run_scene
    from meshes.check import MeshError

    log = get_logger()
    comm = MPI.COMM_WORLD
    if args.command == "scenes":
        if comm.rank == 0:
            for p in sorted(sc.SHIPPED.glob("*.toml")):
                print(f"{p.stem:10s} {p.read_text().splitlines()[0].lstrip('# ')}")
        return 0
    try:
        if args.resume is not None:
            out = args.resume
            scene, ck = _resume(args, comm)
            sim = Simulation(scene, comm, resume=ck)
        else:
            if args.scene is None or args.out is None:
                raise sc.SceneError("run needs SCENE and --out DIR (or --resume DIR)")
            scene = sc.load(args.scene, sc.parse_set(args.set))
            out = prepare_folder(comm, args.out, args.overwrite)
            sim = Simulation(scene, comm)
    except (sc.SceneError, MeshError, OutputError, CheckpointError, ValueError) as e:
        log.error("error: %s", e)
        return 2
    log.info("scene %s: Gamma = %g, %d vertices, dt = %g, %d steps, %d rank(s) -> %s",
             scene["name"], scene["gamma"], sim.mesh.topology.index_map(0).size_global,
             sim.dt, sim.nsteps, comm.size, out)
    import signal

    from membrane_fem.run import STOP_REQUESTED, request_stop

    def _terminate(signum, frame):  # SIGTERM (a batch system's limit) or Ctrl-C: stop after
        if STOP_REQUESTED["signal"] is not None:  # this step; a second signal stops at once
            raise KeyboardInterrupt(f"signal {signum}")
        request_stop(signum)

    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, _terminate)
    try:
        run_scene(sim, out, progress=not args.no_progress)
    except RunFailure:
        return 3
    except MeshError as e:  # a remesh that did not give a valid surface
        log.error("run stopped: %s; the checkpoint is unchanged", e)
        return 3
    except KeyboardInterrupt:
        return 130
    return 0


#: Keys a resume may change: extending the run, how its mesh is kept and how its steps are
#: chosen from now on (stops, remeshing, redistribution, the error control's tolerance; 0: the
#: nominal step under the move limit; the nominal step itself); nothing that alters its past.
#: meta.json records each resume.
RESUMABLE = ("time.t_end", "time.max_steps", "time.stop_at_neck", "time.stop_at_contact",
             "time.tolerance", "time.hold_contact", "time.stall_steps", "time.dt", "time.dt_min",
             "time.dt_max",
             "mesh.remesh_quality", "mesh.remesh_edge", "mesh.redistribute",
             "mesh.redistribute_strength", "mesh.redistribute_energy")


def _resume(args, comm):
    """The stored scene (with allowed overrides) and the checkpoint of ``--resume DIR``."""
    from membrane_fem import checkpoint
    from membrane_fem import scene as sc

    folder = args.resume
    stored_path = folder / "scene.toml"
    if not stored_path.is_file():
        raise sc.SceneError(f"--resume {folder}: no scene.toml there (not a run folder)")
    overrides = sc.parse_set(args.set)
    bad = sorted(set(overrides) - set(RESUMABLE))
    if bad:
        raise sc.SceneError(f"--resume may only change {', '.join(RESUMABLE)}; got "
                            f"{', '.join(bad)}")
    scene = sc.load(stored_path, overrides)
    if args.scene is not None:
        given = sc.load(args.scene)
        differ = [k for k, v in given.items()
                  if k not in RESUMABLE and v != scene[k]
                  and not (v in (0, 0.0) and sc.KEYS[k].default in (0, 0.0))]
        if differ:
            raise sc.SceneError(
                f"scene {args.scene} does not match the run in {folder}: "
                + ", ".join(f"{k} = {given[k]!r} (run: {scene[k]!r})" for k in differ))
    ck = checkpoint.read(folder, comm)
    if overrides and comm.rank == 0:  # the run's settings from now on (meta.json: the history)
        stored_path.write_text(sc.dumps(scene))
    return scene, ck


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
