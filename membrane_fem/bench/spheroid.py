"""Bending energy of spheroids: FEM (curvature degree 1 and 2), the DDG baseline, Mem3DG.

Reference: E_b = kappa_b int H^2 dA of the spheroid x^2/a^2 + y^2/a^2 + z^2/c^2 = 1 by 1-D
quadrature over the polar angle (surface of revolution; principal curvatures
k1 = a c / q^3, k2 = c / (a q), q^2 = a^2 cos^2 t + c^2 sin^2 t, dA = 2 pi a sin t q dt).
Meshes: the gmsh unit sphere scaled by (a, a, c) (P2 nodes stay on the spheroid). Wall time:
computing the energy on a given mesh (FEM: forms, assembly, the curvature mass solve; DDG:
numpy), best of 3; mesh generation is not counted.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mpi4py import MPI
from scipy.integrate import quad

from membrane_fem import _backend  # noqa: F401

# isort: split

from membrane_fem import ddg
from membrane_fem.bench.common import best_of
from membrane_fem.bench.mem3dg_bending import Mem3DGBending
from membrane_fem.geometry import create_surface_mesh
from membrane_fem.shape import shape_quantities
from meshes.sphere import sphere_arrays

SHAPES = {"oblate": (1.0, 0.5), "prolate": (1.0, 2.0)}
MESHES = [412, 800, 1600, 3230, 12208]


def reference(a: float, c: float) -> float:
    """E_b of the (a, a, c) spheroid by quadrature over the polar angle."""
    def integrand(t):
        q = np.sqrt(a**2 * np.cos(t) ** 2 + c**2 * np.sin(t) ** 2)
        H = 0.5 * (a * c / q**3 + c / (a * q))
        return H**2 * 2 * np.pi * a * np.sin(t) * q

    return quad(integrand, 0.0, np.pi, epsabs=0, epsrel=1e-13, limit=200)[0]


def fem_energy(x, cells, degree: int) -> tuple[float, float]:
    """The FEM's E_b on the P2 mesh (x, cells) with curvature degree ``degree``, and its best
    wall time."""
    mesh = create_surface_mesh(MPI.COMM_SELF, x, cells, 2)
    q, wall = best_of(lambda: shape_quantities(mesh, curvature_degree=degree))
    return q["E_b"], wall


def ddg_energy(x, cells) -> tuple[float, float]:
    """The DDG baseline's E_b on the P1 mesh (x, cells), and its best wall time."""
    m = ddg.DDGMembrane(x, cells, gamma=0.0)
    e, wall = best_of(m.bending_energy)
    return float(e), wall


def mem3dg_energy(x, cells) -> tuple[float, float] | None:
    """Mem3DG's bending energy in our convention (its 2 K_b int H^2, halved) and the best wall
    time of one energy evaluation; None if pymem3dg is not installed (docs/ddg.md, "Mem3DG")."""
    try:
        import pymem3dg  # noqa: F401
    except ImportError:
        return None
    m = Mem3DGBending(np.asarray(x, float), np.asarray(cells, np.int64))
    (e, _), wall = best_of(lambda: m.evaluate(x))
    return 0.5 * e, wall


def energies(p2: tuple, p1: tuple, name: str, ref: float) -> list[dict]:
    """Every method's E_b of the ``name`` spheroid from the P2 and P1 sphere meshes
    ``p2``, ``p1`` (``sphere_arrays``: nodes, cells)."""
    (x2, c2), (x1, c1) = p2, p1
    a, c = SHAPES[name]
    s = np.array([a, a, c])
    rows = []
    for deg in (1, 2):
        e, w = fem_energy(x2 * s, c2, deg)
        rows.append({"method": f"fem_p2geom_k{deg}", "E_b": e, "wall_s": w})
    d = ddg_energy(x1 * s, c1)
    rows.append({"method": "ddg", "E_b": d[0], "wall_s": d[1]})
    m = mem3dg_energy(x1 * s, c1)
    if m is not None:
        rows.append({"method": "mem3dg", "E_b": m[0], "wall_s": m[1]})
    for r in rows:
        r.update(shape=name, vertices=int(len(np.unique(c2[:, :3]))),
                 rel_error=abs(r["E_b"] / ref - 1.0))
        print(json.dumps(r), flush=True)
    return rows


def main(quick: bool, json_path: Path) -> None:
    """``scripts/bench_spheroid.py``: every mesh of :data:`MESHES` (412 and 800 with
    ``quick``, then nothing is written)."""
    meshes = MESHES[:2] if quick else MESHES
    results: dict = {"reference": {k: reference(*v) for k, v in SHAPES.items()}, "runs": []}
    for n in meshes:
        p2, p1 = sphere_arrays(n, 2), sphere_arrays(n, 1)
        for name in SHAPES:
            results["runs"] += energies(p2, p1, name, results["reference"][name])
    if not quick:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(results, indent=2) + "\n")
