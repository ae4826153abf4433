"""Strong scaling of the time step on 1 and 2 ranks (MPI + PETSc/MUMPS), with a model for more.

For each mesh (default 12208 and 50000 vertices) the growth scene (Gamma = 1, noise) runs a few
steps under ``mpiexec -n P`` for P = 1, 2; status.json gives the wall time of the time loop and
its phases (curvature, assembly, factorisation, solve). Per phase, the speed-up from 1 to 2 ranks
gives an Amdahl fraction f (T(P) = T(1) (f + (1 - f)/P)), from which T(P) for P = 4..64 is
modelled (an optimistic bound: MUMPS factorisation scales worse than this at large P, and
communication grows). Gmsh runs on rank 0 before the loop and is not timed.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


def one(vertices: int, ranks: int, steps: int, folder: Path) -> dict:
    """One growth run under ``mpiexec -n ranks``: wall time per step, by phase, and memory."""
    exe = Path(sys.executable).parent
    mpiexec = exe / "mpiexec" if (exe / "mpiexec").exists() else shutil.which("mpiexec")
    dt = 1e-4
    cmd = [str(mpiexec), "-n", str(ranks), str(exe / "membrane-fem"), "run", "growth",
           "--out", str(folder), "--overwrite", "--no-progress",
           "--set", "gamma=1", "--set", f"mesh.vertices={vertices}",
           "--set", f"time.dt={dt}", "--set", f"time.t_end={steps * dt}",
           "--set", "output.shapes=false", "--set", "output.checkpoints=false",
           "--set", "output.snapshots=false", "--set", "analysis.intersections=false",
           "--set", "time.adaptive=false"]
    rss0 = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    r = subprocess.run(cmd, capture_output=True, text=True,
                       env=dict(os.environ, PYTHONWARNINGS="ignore"))
    if r.returncode:
        raise RuntimeError(r.stderr[-2000:])
    st = json.loads((folder / "status.json").read_text())
    n = st["solves"]
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB, largest process so far
    return {"ranks": ranks, "steps": n, "wall_per_step_s": st["wall_seconds"] / n,
            "phases_per_step_s": {k: v / n for k, v in st["timings"].items()},
            "peak_rss_per_process_GiB": (rss / 2**20 if rss > rss0 else None)}


def amdahl(t1: float, t2: float) -> float:
    """Serial fraction f from T(2) = T(1) (f + (1 - f) / 2)."""
    return min(max(2.0 * t2 / t1 - 1.0, 0.0), 1.0)


def mesh_entry(runs: list[dict]) -> dict:
    """The speed-up, serial fraction, per-phase speed-ups and the model of one mesh's runs."""
    a, b = runs
    f = amdahl(a["wall_per_step_s"], b["wall_per_step_s"])
    phases = {k: {"t1": a["phases_per_step_s"][k], "t2": b["phases_per_step_s"].get(k, 0.0),
                  "speedup": a["phases_per_step_s"][k]
                  / max(b["phases_per_step_s"].get(k, 0.0), 1e-12)}
              for k in a["phases_per_step_s"]}
    model = {p: a["wall_per_step_s"] * (f + (1 - f) / p) for p in (4, 8, 16, 32, 64)}
    return {"runs": runs, "speedup_2": a["wall_per_step_s"] / b["wall_per_step_s"],
            "serial_fraction": f, "phases": phases, "model_wall_per_step_s": model}


def main(meshes: list[int], steps: int, json_path: Path) -> None:
    """``scripts/bench_scaling.py``: every mesh on 1 and 2 ranks; the other meshes' entries of
    ``json_path`` are kept (a mesh measured again is replaced), written after every mesh."""
    results = json.loads(json_path.read_text()) if json_path.exists() else {"meshes": {}}
    results.update({"cores": os.cpu_count(), "load_average_before": list(os.getloadavg())})
    with tempfile.TemporaryDirectory() as tmp:
        for nv in meshes:
            runs = [one(nv, p, steps, Path(tmp) / f"{nv}_{p}") for p in (1, 2)]
            results["meshes"][str(nv)] = mesh_entry(runs)
            print(nv, json.dumps(results["meshes"][str(nv)], indent=1), flush=True)
            json_path.parent.mkdir(parents=True, exist_ok=True)
            json_path.write_text(json.dumps(results, indent=2) + "\n")
