"""Contact cost against vertex count on near-contact shapes.

Shape: the unit sphere with its upper half folded into the lower one (two nested caps, the
inner one a rest gap below the outer, meeting at the equator), so that most of the surface is in
contact range and faces are flagged. For each mesh the contact is evaluated with the automatic
parameters of a Gamma = 1 scene (gap h, cutoff 2.25 gap, depth 1) and, up to
``fixed_max`` (12208) vertices, with the paper's fixed r_c = 0.15 R. The share of a step uses the
measured per-step solver time of docs/benchmarks/bench_core.json where it has that mesh.

:func:`held_cost`: on a run's checkpoint (a shape in contact), a fresh evaluation and one with
the subdivision and pairs held (the error estimate's; its pairs by index, and matched by key as
on several ranks), at several depths with the run's gap, xi and cutoff.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mpi4py import MPI

from membrane_fem import _backend  # noqa: F401

# isort: split

from membrane_fem import scene as sc
from membrane_fem.build import contact_params
from membrane_fem.contact import ContactParams, ContactSet, TangentPointContact, flat_sheet_pressure
from membrane_fem.geometry import create_surface_mesh, mean_edge_length
from meshes.sphere import sphere_arrays

ROOT = Path(__file__).resolve().parents[2]
CORE = ROOT / "docs" / "benchmarks" / "bench_core.json"  # read: per-step solver times
DESCRIPTION = "Contact cost against vertex count on near-contact shapes -> JSON (``--json``)."


def folded_sphere(x: np.ndarray, gap: float) -> np.ndarray:
    """Fold the upper hemisphere into the lower one, ``gap`` inside it away from the rim."""
    y = x.copy()
    up = y[:, 2] > 0
    z = y[up, 2]
    r_in = 1.0 - gap * np.minimum(1.0, z / 0.2)
    y[up] = np.column_stack([y[up, 0], y[up, 1], -z]) * r_in[:, None]
    return y


def measure(n: int, cutoff: float, repeat: int) -> dict:
    """The median contact evaluation time on the folded ``n``-vertex sphere, and its counts."""
    x, cells = sphere_arrays(n, 2)
    mesh = create_surface_mesh(MPI.COMM_SELF, x, cells, 2)
    edge = mean_edge_length(mesh)
    scene = sc.load("collapse_reference", {"contact.cutoff": cutoff, "mesh.vertices": n})
    params = contact_params(scene, edge)
    mesh.geometry.x[:] = folded_sphere(mesh.geometry.x, scene["contact.gap"])
    ct = TangentPointContact(mesh, params)
    times = []
    for _ in range(repeat):
        res = ct.evaluate()
        times.append(res.seconds)
    nv = mesh.topology.index_map(0).size_global
    return {"vertices": nv, "mean_edge": edge, "gap": scene["contact.gap"],
            "cutoff": params.cutoff, "xi": params.xi, "seconds": float(np.median(times)),
            "points": res.npoints, "pairs": res.npairs, "flagged_faces": res.nflagged,
            "cells": int(len(cells))}


def main(sizes: list[int], fixed_max: int, repeat: int, json_path: Path) -> None:
    """``scripts/bench_contact.py``: both cutoffs on every size, and the fitted exponents of
    the time over the three largest meshes (t ~ N^k and t / log N ~ N^k)."""
    core = {}
    if CORE.exists():
        for row in json.loads(CORE.read_text()).get("step_split", []):
            core[row["vertices"]] = row["per_step_s"]
    out = {"description": DESCRIPTION, "automatic_cutoff": [], "fixed_cutoff": []}
    for n in sizes:
        row = measure(n, 0.0, repeat)
        step = core.get(row["vertices"])
        if step:
            row["solver_step_s"] = step
            row["share_of_step"] = row["seconds"] / (row["seconds"] + step)
        out["automatic_cutoff"].append(row)
        print(json.dumps(row), flush=True)
        if n <= fixed_max:
            row = measure(n, 0.15, repeat)
            out["fixed_cutoff"].append(row)
            print(json.dumps(row), flush=True)
    for key in ("automatic_cutoff", "fixed_cutoff"):
        rows = out[key]
        if len(rows) >= 3:
            nv = np.array([r["vertices"] for r in rows[-3:]], float)
            t = np.array([r["seconds"] for r in rows[-3:]])
            out[f"{key}_exponent"] = float(np.polyfit(np.log(nv), np.log(t), 1)[0])
            out[f"{key}_exponent_nlogn"] = float(np.polyfit(np.log(nv), np.log(t / np.log(nv)),
                                                            1)[0] + 0.0)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {json_path}")


def held_cost(folder: Path, depths: list[int], repeat: int, json_path: Path) -> dict:
    """Fresh and held evaluation seconds (best of ``repeat``) on ``folder``'s checkpoint."""
    import time

    scene = sc.load(folder / "scene.toml")
    with np.load(folder / "checkpoint.npz") as z:
        x, cells, t = z["x"], z["cells"], float(z["t"])
    mesh = create_surface_mesh(MPI.COMM_SELF, x, cells, 2)
    xi = scene["contact.xi"]
    out = {"description": "fresh and held contact evaluations on a run's checkpoint",
           "folder": str(folder), "t": t, "rows": []}
    for depth in depths:
        params = ContactParams(xi=xi, cutoff=scene["contact.cutoff"], depth=depth,
                               flag_pressure=flat_sheet_pressure(
                                   xi, 3.0, scene["contact.flag_distance"]))
        ct = TangentPointContact(mesh, params)
        res = ct.evaluate()
        held = ct.held()
        by_key = ContactSet(flags=held.flags, pair_keys=held.pair_keys)  # the MPI path
        times: dict[str, list[float]] = {"fresh_s": [], "held_s": [], "held_by_key_s": []}
        for _ in range(repeat):
            for key, hold in (("fresh_s", None), ("held_s", held), ("held_by_key_s", by_key)):
                tick = time.perf_counter()
                ct.evaluate(hold=hold)
                times[key].append(time.perf_counter() - tick)
        row = {"depth": depth, "points": res.npoints, "pairs": res.npairs,
               "flagged_faces": res.nflagged, **{k: min(v) for k, v in times.items()}}
        out["rows"].append(row)
        print(json.dumps(row), flush=True)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {json_path}")
    return out
