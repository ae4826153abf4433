"""Repeated solves with a contact stiffness, serial or under mpiexec: the resident memory of each
rank after every solve, to a .npy file (rank 0).

Usage: python tests/mpi_memory_case.py OUT.npy [lu|lagged]
"""

from __future__ import annotations

import sys

import numpy as np
from mpi4py import MPI

from membrane_fem import scene as sc
from membrane_fem.simulation import Simulation


def _rss_mib() -> float:
    with open("/proc/self/status") as f:
        kib = next(line for line in f if line.startswith("VmRSS:")).split()[1]
    return int(kib) / 1024.0


def main(out: str, linear: str = "lu", solves: int = 30) -> None:
    comm = MPI.COMM_WORLD
    s = sc.load({"gamma": 1.0, "mesh": {"vertices": 412},
                 "initial": {"kind": "mode", "l": 4, "amplitude": 1e-3},
                 "time": {"dt": 1e-3, "t_end": 0.01}, "output": {"shapes": False},
                 "solver": {"linear": linear}})
    solver = Simulation(s, comm=comm).solver
    rows = solver.node_rows()
    own = solver.mesh.geometry.index_map().size_local
    rng = np.random.default_rng(comm.rank)
    rss = []
    for _ in range(solves):
        # a new pattern every solve, as contact pairs come and go: 2e5 entries coupling owned
        # nodes to nodes a few indices away (little fill), symmetric and diagonally dominant
        i = rng.integers(0, own, 20000)
        j = np.clip(i + rng.integers(-8, 9, i.size), 0, own - 1)
        r, c = rows[i].ravel(), rows[j].ravel()
        v = np.full(r.size, -1e-3)
        diag = np.concatenate([rows[i].ravel(), rows[j].ravel()])
        coo = (np.concatenate([r, c, diag]), np.concatenate([c, r, diag]),
               np.concatenate([v, v, np.full(diag.size, 2e-3)]))
        solver.solve(stiffness=coo)
        rss.append(_rss_mib())
    rss = comm.gather(rss, root=0)
    if comm.rank == 0:
        np.save(out, np.array(rss))


if __name__ == "__main__":
    main(*sys.argv[1:])
