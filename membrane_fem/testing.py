"""Bad inputs and the tiny run they are tried on: the cases that tests/test_cli.py asserts and
scripts/bad_inputs.py tabulates (docs/robustness.md), kept in one place so the two cannot drift
apart."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from meshes.io import write_msh

#: A run of four steps on the 412-vertex sphere, no progress bar.
TINY = ["--set", "mesh.vertices=412", "--set", "time.t_end=0.004", "--set", "time.dt=0.001",
        "--no-progress"]

#: Scene values the set-up refuses: (``--set`` arguments, a part of the message).
BAD = [
    (["--set", "gamma=-1"], "gamma must be"),
    (["--set", "gamma=nan"], "gamma must be"),
    (["--set", "time.dt=0"], "time.dt must be"),
    (["--set", "time.dt=-0.1"], "time.dt must be"),
    (["--set", "colour=3"], "unknown scene key"),
    (["--set", "solver.lagged_lu=true"], 'write solver.linear = "lagged"'),
    (["--set", "solver.linear=cg"], "solver.linear must be one of"),
    (["--set", "time.stall_steps=-1"], "time.stall_steps must be"),
    (["--set", "initial.kind=cube"], "initial.kind must be one of"),
    (["--set", "mesh.order=3"], "mesh.order must be one of"),
    (["--set", "initial.l=2", "--set", "initial.m=5"], "|m| <= l"),
    (["--set", "contact.enabled=true"], "no pressure to set xi"),
    (["--set", "gamma=1", "--set", "contact.enabled=true", "--set", "contact.gap=0.1",
      "--set", "contact.cutoff=0.15"], "at most half of contact.cutoff"),
    (["--set", "gamma=1", "--set", "contact.enabled=true", "--set", "contact.cutoff=0.15"],
     "too coarse for contact.cutoff"),
    (["--set", "contact.depth=9"], "contact.depth must be"),
    (["--set", "contact.taper=1"], "contact.taper must be"),
    (["--set", "time.dt_min=0.01"], "time.dt_min"),
    (["--set", "time.stop_at_contact=true"], "needs contact.enabled"),
    (["--set", "osmotic.reduced_volume=1"], "osmotic.reduced_volume must be"),
    (["--set", "osmotic.reduced_volume=-0.2"], "osmotic.reduced_volume must be"),
    (["--set", "osmotic.reduced_volume=nan"], "osmotic.reduced_volume must be"),
    (["--set", "osmotic.reduced_volume=0.5"], "needs gamma > 0"),
    (["--set", "membrane.permeability=0"], "membrane.permeability must be"),
    (["--set", "membrane.permeability=-1"], "membrane.permeability must be"),
    (["--set", "membrane.permeability=nan"], "membrane.permeability must be"),
    (["--set", "membrane.permeability=leaky"], "membrane.permeability must be float"),
    (["--set", "initial.kind=noise", "--set", "initial.amplitude=0.1"],
     "inverted or degenerate"),
]

#: Mesh files the set-up refuses: (kind of :func:`mesh_file`, a part of the message).
BAD_MESHES = [("open", "open surface"), ("nonmanifold", "non-manifold"),
              ("flipped", "inconsistent orientation")]


def octahedron() -> tuple[np.ndarray, np.ndarray]:
    """The closed, outward-oriented octahedron: nodes and triangles."""
    x = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    t = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                  [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    return x, t


def mesh_file(folder: Path, kind: str) -> Path:
    """A broken octahedron as ``folder/<kind>.msh``: ``open`` (a face missing),
    ``nonmanifold`` (a fin on an edge) or ``flipped`` (one face turned over)."""
    x, t = octahedron()
    if kind == "open":
        t = t[:-1]
    elif kind == "nonmanifold":
        x = np.vstack([x, [[0.5, 0.5, 0.5]]])
        t = np.vstack([t, [[0, 2, 6]]])
    elif kind == "flipped":
        t = t.copy()
        t[3] = t[3, [0, 2, 1]]
    path = folder / f"{kind}.msh"
    write_msh(path, x, t)
    return path
