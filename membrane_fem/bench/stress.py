"""Stability stress sweep: Gamma, time step, mesh and noise amplitude pushed to their limits.

Each case is a real ``membrane-fem run`` of white noise (the ``growth`` scene with overrides) for
``steps`` nominal steps, with the step limiter on (default) or off (``time.adaptive=false``).
Outcome per run:

* finished: exit 0, every row of timeseries.csv finite;
* stopped: exit 3 with a cause in status.json (a clean, diagnosed stop);
* refused: exit 2, the set-up refused the input with a message (e.g. an initial shape whose
  noise already inverts elements);
* blew up: anything else (a crash, a non-finite row that was written, or a hang past
  ``timeout`` seconds). The sweep's claim is that this column stays empty.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from membrane_fem.bench.common import replace_section

BEGIN, END = "<!-- stress:begin -->", "<!-- stress:end -->"


#: The largest admissible white-noise amplitude shrinks on finer meshes: the noise is per mode up to
#: the mesh's resolution, so finer meshes get more (and shorter) modes. Vertex-count cases use
#: this amplitude (the quick sweep found 0.01 inverts elements of the 3230 mesh at set-up).
FINE_AMPLITUDE = 1e-3


def cases(quick: bool) -> list[dict]:
    """The cases: one factor at a time around the base, then the hard corners."""
    base = {"gamma": 1.0, "factor": 1, "vertices": 800, "amplitude": 1e-2, "adaptive": True,
            "redistribute": False}
    grid = {"gamma": [0.5, 1.0, 2.0, 5.0], "factor": [1, 2, 4, 8],
            "vertices": [800, 3230] if quick else [800, 3230, 12208],
            "amplitude": [1e-3, 1e-2, 0.1], "adaptive": [True, False],
            "redistribute": [False, True]}
    seen = []
    for key, values in grid.items():  # one factor at a time around the base
        for v in values:
            c = dict(base, **{key: v})
            if key == "vertices" and v > 800:
                c["amplitude"] = FINE_AMPLITUDE
            if c not in seen:
                seen.append(c)
    for g, f, a in itertools.product([2.0, 5.0], [4, 8], [False, True]):  # hard corners
        c = dict(base, gamma=g, factor=f, adaptive=a)
        if c not in seen:
            seen.append(c)
    seen.append(dict(base, gamma=5.0, factor=8, redistribute=True))
    if not quick:  # the hardest corner on the finest mesh, and a gentler noise there
        seen.append(dict(base, gamma=5.0, factor=8, vertices=12208, amplitude=FINE_AMPLITUDE))
        seen.append(dict(base, vertices=12208, amplitude=1e-4))
    return seen


def run_case(c: dict, steps: int, timeout: float, tmp: Path) -> dict:
    """One case as a ``membrane-fem run`` in ``tmp``, and its outcome."""
    dt = 0.0012 / c["gamma"] ** 2 * c["factor"]
    out = tmp / f"run{len(list(tmp.iterdir()))}"
    args = [sys.executable, "-m", "membrane_fem.cli", "run", "growth", "--out", str(out),
            "--no-progress", "--set", f"gamma={c['gamma']}", "--set", f"time.dt={dt}",
            "--set", f"time.t_end={dt * steps}", "--set", f"mesh.vertices={c['vertices']}",
            "--set", f"initial.amplitude={c['amplitude']}",
            "--set", f"time.adaptive={'true' if c['adaptive'] else 'false'}",
            "--set", f"mesh.redistribute={'true' if c['redistribute'] else 'false'}",
            "--set", "output.every=1000000", "--set", "analysis.intersections=false",
            "--set", "time.dt_check=false",  # long steps on purpose: stability, not accuracy
            # a step budget: the limiter may take many short steps; past it the run stops
            # cleanly (max_steps) instead of running for hours on the finest mesh
            "--set", f"time.max_steps={(3 if c['vertices'] > 3230 else 10) * steps}"]
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    tick = time.perf_counter()
    try:
        r = subprocess.run(args, capture_output=True, text=True, env=env, timeout=timeout)
        code, err = r.returncode, r.stderr
    except subprocess.TimeoutExpired:
        code, err = None, "timeout"
    wall = time.perf_counter() - tick
    res = dict(c, dt=dt, exit=code, wall_s=round(wall, 1))
    rows = []
    if (out / "timeseries.csv").exists():
        with open(out / "timeseries.csv") as f:
            rows = list(csv.DictReader(f))
    finite = all(math.isfinite(float(v)) for r in rows for v in r.values())
    status = {}
    if (out / "status.json").exists():
        status = json.loads((out / "status.json").read_text())
    res.update(rows=len(rows), t_reached=float(rows[-1]["t"]) if rows else 0.0,
               min_dt=min((float(r["dt"]) for r in rows), default=float("nan")),
               min_quality=min((float(r["min_quality"]) for r in rows), default=float("nan")))
    if code == 0 and finite:
        res["outcome"] = "finished"
    elif code == 3 and status.get("cause") and finite:
        res["outcome"] = "stopped"
        res["cause"] = status["cause"]
    elif code == 2:  # refused as bad input before the first step, with a message
        res["outcome"] = "refused"
        res["cause"] = (err.strip().splitlines() or ["?"])[-1].replace("[membrane-fem] ", "")
    else:
        res["outcome"] = "blew up"
        res["cause"] = (err.strip().splitlines() or ["?"])[-1][:200]
    return res


def write(results: list[dict], steps: int, out: Path, doc: Path) -> str:
    """The JSON ``out`` and the table in the stress section of ``doc``; returns the summary."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"steps": steps, "runs": results}, indent=2) + "\n")
    lines = ["| Γ | Δt / nominal | vertices | amplitude | limiter | redistribution | outcome | "
             "t reached | steps | min Δt | min quality | wall s | cause |",
             "| --- " * 13 + "|"]
    for r in results:
        lines.append(f"| {r['gamma']} | {r['factor']} | {r['vertices']} | {r['amplitude']} | "
                     f"{'on' if r['adaptive'] else 'off'} | "
                     f"{'on' if r.get('redistribute') else 'off'} | {r['outcome']} | "
                     f"{r['t_reached']:.4g} | {r['rows']} | {r['min_dt']:.3g} | "
                     f"{r.get('min_quality', float('nan')):.3g} | {r['wall_s']} | "
                     f"{r.get('cause', '').replace('|', '/')} |")
    counts = {k: sum(r["outcome"] == k for r in results)
              for k in ("finished", "stopped", "refused", "blew up")}
    summary = (f"{len(results)} runs of {steps} nominal steps: {counts['finished']} "
               f"finished, {counts['stopped']} stopped cleanly, {counts['refused']} refused at "
               f"set-up, {counts['blew up']} blew up.")
    replace_section(doc, BEGIN, END, f"{summary}\n\n" + "\n".join(lines),
                    missing="# Robustness\n",
                    append=f"\n## Stability stress sweep\n\n{BEGIN}\n{END}\n")
    return summary


_CASE_KEYS = ("gamma", "factor", "vertices", "amplitude", "adaptive", "redistribute")


def main(quick: bool, steps: int, timeout: float, merge: bool, json_path: Path,
         doc: Path) -> None:
    """``scripts/stress.py``: every case not yet in ``json_path`` (with ``merge``, same
    ``steps``), the tables rewritten after each run (an interruption loses nothing)."""
    results: list[dict] = []
    if merge and json_path.exists():
        old = json.loads(json_path.read_text())
        if old.get("steps") == steps:
            results = old["runs"]
    done = [{k: r.get(k, False) for k in _CASE_KEYS} for r in results]
    with tempfile.TemporaryDirectory() as d:
        for c in cases(quick):
            if c in done:
                continue
            res = run_case(c, steps, timeout, Path(d))
            results.append(res)
            print(json.dumps(res), flush=True)
            write(results, steps, json_path, doc)
    print(write(results, steps, json_path, doc))
