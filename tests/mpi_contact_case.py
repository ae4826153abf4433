"""Contact on two curved sheets, serial or under mpiexec: energy and node forces to a .npz file.

Usage: python tests/mpi_contact_case.py OUT.npz
"""

from __future__ import annotations

import sys

import numpy as np
from mpi4py import MPI

from membrane_fem.contact import ContactParams, TangentPointContact
from membrane_fem.geometry import create_surface_mesh
from sheets import two_sheets  # tests/, the directory of this script (sys.path[0])


def main(out: str) -> None:
    comm = MPI.COMM_WORLD
    x = c = None
    if comm.rank == 0:
        x, c = two_sheets(10, 1.0, 0.08, order=2, bend=0.4, offset=0.02)
    mesh = create_surface_mesh(comm, x, c, 2)
    ct = TangentPointContact(mesh, ContactParams(xi=1e-4, depth=2, cutoff=0.3,
                                                 flag_pressure=0.02))
    im = mesh.geometry.index_map()
    own = im.size_local
    allgid = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
    ct.set_node_rows(3 * allgid[:, None] + np.arange(3))  # rows in input numbering
    res = ct.evaluate()
    stiff = ct.stiffness(rel_cut=0.0)
    held = ct.held()  # the error estimate's held contact model, after a dilation (alpha = 4:
    mesh.geometry.x[:] *= 1.01  # E_c scale invariant) that moves pairs out of the cutoff
    kept = ct.evaluate(hold=held)
    fresh = ct.evaluate(flags=held.flags)
    gid = allgid[:own]
    parts = comm.gather((gid, res.node_grad[:own]), root=0)
    coo = comm.gather(stiff, root=0)
    if comm.rank == 0:
        n = sum(len(p[0]) for p in parts)
        grad = np.zeros((n, 3))
        for g, v in parts:
            grad[g] = v
        rows, cols, vals = (np.concatenate(z) for z in zip(*coo, strict=True))
        H = np.zeros((3 * n, 3 * n))
        np.add.at(H, (rows, cols), vals)
        np.savez(out, energy=res.energy, grad=grad, npoints=res.npoints,
                 nflagged=res.nflagged, ranks=comm.size, H=H, npairs=res.npairs,
                 held_energy=kept.energy, held_npairs=kept.npairs, fresh_npairs=fresh.npairs)


if __name__ == "__main__":
    main(sys.argv[1])
