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
    plot = sub.add_parser("plot", help="draw a run folder's energies, powers, power-budget "
                          "residual and dt to a PNG (no PETSc needed)")
    plot.add_argument("folder", type=Path, metavar="RUN_DIR", help="run folder (timeseries.csv)")
    plot.add_argument("--out", type=Path, metavar="PNG", help="figure (default RUN_DIR/plot.png)")
    args, petsc_args = parser.parse_known_args(argv)
    bad = unknown_options(petsc_args, [a for p in (run, parser) for a in p._option_string_actions])
    if bad:
        parser.error(bad)

    if args.command == "plot":  # reads CSV/TOML only: return before PETSc and MPI start
        from membrane_fem.plot import PlotError, plot_run

        try:
            print(plot_run(args.folder, args.out))
        except PlotError as e:
            print(f"membrane-fem plot: error: {e}", file=sys.stderr)
            return 2
        return 0

    from membrane_fem import _backend

    _backend.init_petsc(["membrane-fem", *petsc_args])  # PETSc options, e.g. -mf_stokes_ksp_view
    from mpi4py import MPI

    from membrane_fem import scene as sc
    from membrane_fem.checkpoint import CheckpointError
    from membrane_fem.log import get_logger
    from membrane_fem.output import OutputError, check_folder, prepare_folder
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
            if args.out is not None and args.out.resolve() != args.resume.resolve():
                raise OutputError(f"--resume continues the run in its own folder "
                                  f"{args.resume}; drop --out {args.out} (to branch a run, "
                                  "copy its folder first)")
            out = args.resume
            resumed = _resume(args, comm)
            if resumed is None:  # nothing to do: said so, nothing written
                return 0
            scene, ck = resumed
            sim = Simulation(scene, comm, resume=ck)
        else:
            if args.scene is None or args.out is None:
                raise sc.SceneError("run needs SCENE and --out DIR (or --resume DIR)")
            scene = sc.load(args.scene, sc.parse_set(args.set))
            check_folder(comm, args.out, args.overwrite)  # before anything is built
            sim = Simulation(scene, comm)  # the mesh (file) is checked here
            out = prepare_folder(comm, args.out, args.overwrite)  # only now is anything deleted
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


#: PETSc options the command line passes on: the solvers' own prefixes, and PETSc's global
#: diagnostics. Anything else is refused before the run (a misspelt flag is not a PETSc option).
PETSC_PREFIXES = ("-mf_",)
PETSC_GLOBAL = ("-log_view", "-log_view_memory", "-log_trace", "-options_left", "-info",
                "-malloc_debug", "-malloc_dump", "-on_error_abort", "-help", "-memory_view",
                "-options_view", "-check_pointer_intensity", "-fp_trap")


def unknown_options(extra: list[str], known: list[str]) -> str | None:
    """Why the arguments argparse did not take are not PETSc options (``None``: they are).

    PETSc options are ``-name [value]`` with a single dash and a prefix of
    :data:`PETSC_PREFIXES` (or one of :data:`PETSC_GLOBAL`); a value follows its option.
    """
    import difflib

    for i, tok in enumerate(extra):
        if tok.startswith("--"):
            near = difflib.get_close_matches(tok.split("=")[0], known, n=1)
            return (f"unknown option {tok}" + (f" (did you mean {near[0]}?)" if near else "")
                    + "; PETSc options take one dash, e.g. -mf_stokes_ksp_view")
        if tok.startswith("-") and not _is_number(tok):
            if not (tok.startswith(PETSC_PREFIXES) or tok in PETSC_GLOBAL):
                return (f"unknown option {tok}: PETSc options must start with "
                        f"{' or '.join(PETSC_PREFIXES)} (the solvers' prefixes mf_stokes_, "
                        f"mf_curvature_) or be one of {', '.join(PETSC_GLOBAL)}")
        elif i == 0 or not extra[i - 1].startswith("-") or _is_number(extra[i - 1]):
            return f"unrecognised argument {tok}"
    return None


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


#: Keys a resume may change: extending the run, how its mesh is kept and how its steps are
#: chosen from now on (stops, remeshing, redistribution, the error control's tolerance; 0: the
#: nominal step under the move limit; the nominal step itself); nothing that alters its past.
#: meta.json records each resume.
RESUMABLE = ("time.t_end", "time.max_steps", "time.dt_check", "time.stop_at_neck",
             "time.stop_at_contact",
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
    done = _nothing_to_do(folder, scene, ck)
    if done:
        from membrane_fem.log import get_logger

        get_logger().info("nothing to do: %s; the folder is unchanged", done)
        return None
    if overrides and comm.rank == 0:  # the run's settings from now on (meta.json: the history)
        stored_path.write_text(sc.dumps(scene))
    return scene, ck


def _nothing_to_do(folder: Path, scene: dict, ck: dict) -> str | None:
    """Why a resume of the run in ``folder`` would add nothing (``None``: it would)."""
    import json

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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
