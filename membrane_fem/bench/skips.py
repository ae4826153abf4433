"""What each skip saves: per-step cost of the optional work a scene may switch off.

One growth scene (Gamma = 1, noise 1e-4, 3230 vertices, 10 steps at dt = 4e-4, no contact in
reach) run with each optional piece switched on in turn, against the lean default:
  contact on (a sphere far from contact: KD-tree, kernel and detection pass every step),
  the spectrum to l = 16 every step (analysis.spectrum_lmax), a shape frame every step
  (output.every = 1, with the self-intersection check and the snapshot) instead of every 10th,
  and the JIT: building the solver with an empty form cache (a new job on a cluster) against a
  warm one. Reported: wall per step of the time loop and the set-up time.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CASES = {
    "lean": [],
    "contact_on": ["contact.enabled=true", "contact.cutoff=0"],
    "spectrum_l16": ["analysis.spectrum_lmax=16"],
    "frame_every_step": ["output.every=1"],
}


def run(vertices: int, sets: list[str], folder: Path, env: dict) -> dict:
    """One growth run with the scene keys ``sets``: wall per step, by phase, and set-up."""
    exe = Path(sys.executable).parent / "membrane-fem"
    args = [str(exe), "run", "growth", "--out", str(folder), "--overwrite", "--no-progress",
            "--set", "gamma=1", "--set", f"mesh.vertices={vertices}", "--set", "time.dt=4e-4",
            "--set", "time.t_end=0.004", "--set", "output.every=10"]
    for s in sets:
        args += ["--set", s]
    tick = time.perf_counter()
    r = subprocess.run(args, capture_output=True, text=True, env=env)
    total = time.perf_counter() - tick
    if r.returncode:
        raise RuntimeError(r.stderr[-2000:])
    st = json.loads((folder / "status.json").read_text())
    n = st["solves"]
    return {"wall_per_step_s": st["wall_seconds"] / n, "setup_and_exit_s": total
            - st["wall_seconds"], "phases_per_step_s": {k: v / n for k, v in
                                                        st["timings"].items()}}


def main(vertices: int, json_path: Path) -> None:
    """``scripts/bench_skips.py``: every case, the cold JIT cache, and the savings."""
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    out = {"vertices": vertices, "load_average_start": list(os.getloadavg()), "cases": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name, sets in CASES.items():
            out["cases"][name] = run(vertices, sets, Path(tmp) / name, env)
            print(name, json.dumps(out["cases"][name]), flush=True)
        cold = dict(env, XDG_CACHE_HOME=str(Path(tmp) / "empty_cache"))
        out["cases"]["cold_jit_cache"] = run(vertices, [], Path(tmp) / "cold", cold)
        print("cold", json.dumps(out["cases"]["cold_jit_cache"]), flush=True)
    lean = out["cases"]["lean"]
    out["savings"] = {
        name: {"per_step_s": c["wall_per_step_s"] - lean["wall_per_step_s"],
               "per_step_fraction": c["wall_per_step_s"] / lean["wall_per_step_s"] - 1.0}
        for name, c in out["cases"].items() if name not in ("lean", "cold_jit_cache")}
    out["savings"]["warm_jit_cache_setup_s"] = (out["cases"]["cold_jit_cache"]["setup_and_exit_s"]
                                               - lean["setup_and_exit_s"])
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out["savings"], indent=1))
