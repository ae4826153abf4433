"""The linear solvers (``solver.linear`` = lu, lagged, iterative) against mesh size and step.

Each run is the growth scene (Gamma = 1, noise, explicit Euler so that one step is one solve) on
``vertices`` for ``steps`` fixed steps of ``dt_factor`` times the paper's step, in its own
process (peak memory of that process: ``resource.getrusage``), optionally under ``mpiexec``.
status.json gives the wall time of the loop, its phases, the solves, the Krylov iterations and
the factorisations (for ``iterative``: the preconditioner builds). Gmsh runs before the loop and
is not timed.

- ``iterations``: one step from the noise (a zero initial guess and a fresh preconditioner), the
  Krylov iterations of the iterative solver against mesh size and step;
- ``cost``: ``steps`` steps of each solver, wall time per step and peak memory.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

_WRAP = ("import json, resource, sys\n"
         "from membrane_fem.cli import main\n"
         "code = main(sys.argv[1:])\n"
         "from mpi4py import MPI\n"
         "rss = MPI.COMM_WORLD.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
         "if MPI.COMM_WORLD.rank == 0:\n"
         "    print('PEAK_RSS_KIB', rss)\n"
         "sys.exit(code)\n")


def run(vertices: int, linear: str, *, steps: int, dt_factor: float = 1.0, ranks: int = 1,
        folder: Path, petsc: tuple[str, ...] = ()) -> dict:
    """One growth run; wall time per step, phases, iterations and peak memory (all ranks)."""
    dt = 0.0012 * dt_factor
    cmd = [sys.executable, "-c", _WRAP, "run", "growth", "--out", str(folder), "--overwrite",
           "--no-progress", "--set", "gamma=1", "--set", f"mesh.vertices={vertices}",
           "--set", f"time.dt={dt}", "--set", f"time.t_end={steps * dt}",
           "--set", "time.scheme=euler", "--set", "time.adaptive=false",
           "--set", "time.dt_check=false",
           "--set", f"solver.linear={linear}",
           "--set", "output.shapes=false", "--set", "output.checkpoints=false",
           "--set", "output.snapshots=false", "--set", "analysis.intersections=false", *petsc]
    if ranks > 1:
        exe = Path(sys.executable).parent
        mpiexec = exe / "mpiexec" if (exe / "mpiexec").exists() else "mpiexec"
        cmd = [str(mpiexec), "-n", str(ranks), *cmd]
    r = subprocess.run(cmd, capture_output=True, text=True,
                       env=dict(os.environ, PYTHONWARNINGS="ignore"))
    if r.returncode:
        return {"vertices": vertices, "linear": linear, "ranks": ranks, "dt_factor": dt_factor,
                "failed": r.stderr[-1500:]}
    rss = [int(line.split()[1]) for line in r.stdout.splitlines()
           if line.startswith("PEAK_RSS_KIB")]
    st = json.loads((folder / "status.json").read_text())
    n = st["solves"]
    lin = st["linear_solver"]
    return {"vertices": vertices, "linear": linear, "ranks": ranks, "dt_factor": dt_factor,
            "dt": dt, "steps": n, "wall_per_step_s": st["wall_seconds"] / n,
            "phases_per_step_s": {k: v / n for k, v in st["timings"].items()},
            "iterations_per_solve": lin.get("iterations", 0) / n,
            "factorisations": lin.get("factorisations", 0),
            "peak_rss_GiB": rss[0] / 2**20 if rss else None}


def main(kind: str, meshes: list[int], solvers: list[str], steps: int,
         dt_factors: list[float], ranks: int, json_path: Path, petsc: tuple[str, ...] = (),
         label: str = "") -> None:
    """``scripts/bench_linear.py``: the runs of ``kind`` (iterations or cost); each run's entry
    replaces an earlier one of the same key in ``json_path``, written after every run.
    ``petsc``: PETSc options for every run (e.g. a variant of the preconditioner), recorded with
    ``label`` in the key."""
    results = json.loads(json_path.read_text()) if json_path.exists() else {}
    results.setdefault(kind, {})
    results["cores"] = os.cpu_count()
    with tempfile.TemporaryDirectory() as tmp:
        for nv in meshes:
            for linear in solvers:
                for f in dt_factors:
                    key = f"{nv}_{linear}_dt{f:g}_np{ranks}" + (f"_{label}" if label else "")
                    entry = run(nv, linear, steps=steps, dt_factor=f, ranks=ranks,
                                folder=Path(tmp) / key, petsc=petsc)
                    entry["petsc_options"] = " ".join(petsc)
                    entry["load_average_before"] = list(os.getloadavg())
                    results[kind][key] = entry
                    print(key, json.dumps(entry), flush=True)
                    json_path.parent.mkdir(parents=True, exist_ok=True)
                    json_path.write_text(json.dumps(results, indent=2) + "\n")
