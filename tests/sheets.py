"""Test geometry: pairs of (curved) square sheets as one P1/P2 surface mesh, for contact tests."""

from __future__ import annotations

import numpy as np


def sheet(n: int, size: float, order: int, z: float, bend: float = 0.0,
          flip: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """An n x n-square sheet [-size/2, size/2]^2 at height z + bend (x^2 + y^2) / 2.

    Cells in basix node order (vertices, then edges (1,2), (0,2), (0,1)); ``flip`` reverses the
    orientation (normal -z instead of +z).
    """
    m = order * n + 1
    u = np.linspace(-size / 2, size / 2, m)
    X, Y = np.meshgrid(u, u, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), (z + bend * (X**2 + Y**2) / 2).ravel()])
    idx = np.arange(m * m).reshape(m, m)
    cells = []
    k = order
    for i in range(n):
        for j in range(n):
            a, b = idx[k * i, k * j], idx[k * i + k, k * j]
            c, d = idx[k * i + k, k * j + k], idx[k * i, k * j + k]
            for tri in ((a, b, c), (a, c, d)):
                tri = tri[::-1] if flip else tri
                if order == 1:
                    cells.append(tri)
                else:
                    ij = {v: np.argwhere(idx == v)[0] for v in tri}

                    def edge(p, q, ij=ij):
                        r = (ij[p] + ij[q]) // 2
                        return idx[r[0], r[1]]
                    cells.append((*tri, edge(tri[1], tri[2]), edge(tri[0], tri[2]),
                                  edge(tri[0], tri[1])))
    cells = np.array(cells, dtype=np.int64)
    used = np.unique(cells)
    remap = np.full(m * m, -1)
    remap[used] = np.arange(len(used))
    return pts[used], remap[cells]


def two_sheets(n: int, size: float, gap: float, order: int = 2, bend: float = 0.0,
               offset: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Two facing sheets: the lower (normal -z) at z = -gap/2, the upper (normal +z) at +gap/2.

    ``offset`` shifts the upper sheet in x (misaligned lattices).
    """
    x1, c1 = sheet(n, size, order, -gap / 2, -bend, flip=True)
    x2, c2 = sheet(n, size, order, gap / 2, bend)
    x2 = x2 + np.array([offset, 0.0, 0.0])
    return np.vstack([x1, x2]), np.vstack([c1, c2 + len(x1)])
