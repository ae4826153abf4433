"""Where a step's time goes beside the linear solve: assembly by block, curvature, bordering.

On the growth scene's mesh (Gamma = 1, noise; default the paper's 3230 vertices) it measures, for
the two matrix assembly paths (``solver.assembly``: ``petsc``, dolfinx's blocked assembly into a
PETSc matrix whose CSR values are copied into the bordered matrix; ``native``, each block into a
dolfinx CSR matrix copied straight into the bordered matrix, re-assembled only when the geometry
or its constants changed):

- ``MembraneSolver.solve()`` as a whole and by phase (curvature, assembly, factorisation, solve),
  the mean of ``repeat`` calls each on a new geometry (a small move), with a fresh LU: the ratio
  solve() / (factorisation + solve) is the issue's "per-step time over the bare linear solve";
- the second solve at the same geometry with dt/2 (the extrapolated scheme's second solve at
  X^n), where the native path re-assembles only the 1/dt block and the curvature is kept;
- the matrix values alone, and each block by itself in PETSc and natively;
- whole runs with lagged LU and the extrapolated scheme (``steps`` steps, one subprocess per
  path): wall time over factorisation plus Krylov time from status.json, the ratio that matters
  for the fastest configuration.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from membrane_fem import _backend  # noqa: F401

# isort: split

import dolfinx.fem.petsc as fpetsc
from dolfinx import fem

from membrane_fem import scene as msc
from membrane_fem.simulation import Simulation

ROOT = Path(__file__).resolve().parents[2]


def mean_seconds(f, repeat: int) -> float:
    """Mean wall time of ``repeat`` calls of ``f`` after one warm-up call."""
    f()  # warm-up (first-call allocations)
    tick = time.perf_counter()
    for _ in range(repeat):
        f()
    return (time.perf_counter() - tick) / repeat


def solver_timings(mode: str, vertices: int, n: int) -> dict:
    """Fresh-LU solve() timings of one assembly path (new geometry each call), the second
    solve at the same geometry, and the matrix values alone."""
    scene = msc.load("growth", {"gamma": 1.0, "mesh.vertices": vertices, "time.t_end": 0.001,
                                "solver.assembly": mode})
    s = Simulation(scene).solver
    dt = float(s.dt_c.value)
    s.solve()  # warm-up: the first factorisation includes MUMPS' symbolic analysis
    s.move(1e-4)

    def reset():
        for key in s.timings:
            s.timings[key] = 0.0

    reset()
    tick = time.perf_counter()
    for _ in range(n):
        s.solve()
        s.move(1e-4)
    whole = (time.perf_counter() - tick) / n
    phases = {k: v / n for k, v in s.timings.items()}
    linear = phases.get("factor", 0.0) + phases.get("solve", 0.0)
    out = {"assembly": s.assembly, "unknowns": s.N + 6, "solve_call": {
        "seconds": whole, "phases_seconds": phases, "ratio_to_linear_solve": whole / linear}}
    s.solve()
    reset()
    s.set_dt(0.5 * dt)
    tick = time.perf_counter()
    s.solve()  # same geometry, dt / 2
    out["second_solve_same_geometry"] = {"seconds": time.perf_counter() - tick,
                                         "phases_seconds": dict(s.timings)}
    s.set_dt(dt)
    values = native_blocks(s, n, out) if s._blocks is not None else petsc_blocks(s, n, out)
    out["matrix_values_seconds"] = mean_seconds(values, n)
    return out


def native_blocks(s, n: int, out: dict):
    """Each block's native assembly time (into ``out``); returns the values-only assembly."""
    vals = s._coo_values

    def values():
        s._blocks.invalidate()
        s._blocks.assemble(vals, parallel=s.comm.size > 1)

    per_block = {}
    for blk in s._blocks.blocks:
        form, mat = blk.form, blk.mat

        def one(form=form, mat=mat):
            mat.data[:] = 0.0
            fem.assemble_matrix(mat, form)

        i, j = blk.index
        per_block[f"{i}{j}"] = {"native_seconds": mean_seconds(one, n),
                                "values": blk.where.stop - blk.where.start}
    out["blocks_native"] = per_block
    return values


def petsc_blocks(s, n: int, out: dict):
    """Each block's PETSc assembly time and the rigid columns' (into ``out``); returns the
    values-only assembly."""
    def values():
        s.A.zeroEntries()
        fpetsc.assemble_matrix(s.A, s.a)
        s.A.assemble()
        s._coo_values[: s._nnz_A] = s.A.getValuesCSR()[2]

    blocks = {}
    for i, row in enumerate(s.a):
        for j, form in enumerate(row):
            if form is None:
                continue
            M = fpetsc.create_matrix(form)

            def one(M=M, form=form):
                M.zeroEntries()
                fpetsc.assemble_matrix(M, form)
                M.assemble()

            blocks[f"{i}{j}"] = {"petsc_seconds": mean_seconds(one, n),
                                 "nonzeros": int(M.getInfo()["nz_used"])}
            M.destroy()
    out["blocks_petsc"] = blocks
    out["rigid_columns_seconds"] = mean_seconds(s._rigid_columns, n)
    return values


def lagged_run(mode: str, vertices: int, steps: int) -> dict:
    """A growth run with lagged LU and the extrapolated scheme; status.json's ratio."""
    folder = ROOT / "results" / "bench_assembly" / mode
    cmd = [sys.executable, "-m", "membrane_fem.cli", "run", "growth", "--out", str(folder),
           "--overwrite", "--no-progress", "--set", "gamma=1", "--set", f"mesh.vertices={vertices}",
           "--set", "time.scheme=extrapolated", "--set", "solver.linear=lagged",
           "--set", f"time.t_end={steps * 0.0012}", "--set", "output.every=1000",
           "--set", f"solver.assembly={mode}"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    st = json.loads((folder / "status.json").read_text())
    t = st["timings"]
    linear = t["factor"] + t["solve"]
    return {"command": " ".join(cmd[1:]), "steps": st["steps"], "solves": st["solves"],
            "wall_seconds": st["wall_seconds"], "timings": t,
            "linear_solver": st["linear_solver"],
            "ratio_wall_to_linear": st["wall_seconds"] / linear,
            "ratio_solver_phases_to_linear": sum(t.get(k, 0.0) for k in
                                                 ("curvature", "assemble", "factor", "solve"))
            / linear}


def main(vertices: int, repeat: int, steps: int, json_path: Path) -> None:
    """``scripts/bench_assembly.py``: both paths' timings, then (``steps`` > 0) the runs."""
    out: dict = {"vertices": vertices, "load_average_before": list(os.getloadavg())}
    for mode in ("petsc", "native"):
        out[mode] = solver_timings(mode, vertices, repeat)
        print(mode, json.dumps(out[mode]["solve_call"]), flush=True)
    if steps:
        out["lagged_runs"] = {mode: lagged_run(mode, vertices, steps)
                              for mode in ("petsc", "native")}
    out["load_average_after"] = list(os.getloadavg())
    print(json.dumps(out, indent=1))
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(out, indent=2) + "\n")
