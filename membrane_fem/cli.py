"""Command line: ``membrane-fem run SCENE [--set key=value ...] --out DIR``.

Exit codes: 0 finished; 2 bad input (scene, mesh, output folder); 3 the run stopped (failed
solve, non-finite values, inverted element) after writing its last good state.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _parser() -> tuple[argparse.ArgumentParser, argparse.ArgumentParser]:
    """The command line's parser and its ``run`` subparser."""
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
    return parser, run


def main(argv: list[str] | None = None) -> int:
    parser, run = _parser()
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
    from membrane_fem.events import install_signal_handlers
    from membrane_fem.log import get_logger
    from membrane_fem.output import OutputError, check_folder, prepare_folder
    from membrane_fem.resume import load_resume
    from membrane_fem.simulation import RunFailure, Simulation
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
            resumed = load_resume(args.resume, sc.parse_set(args.set), args.scene, comm)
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
    install_signal_handlers()
    try:
        sim.run(out, progress=not args.no_progress)
    except RunFailure:
        return 3
    except KeyboardInterrupt:
        return 130
    return 130 if sim.outcome.status == "interrupted" else 0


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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
