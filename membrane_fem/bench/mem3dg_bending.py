"""Mem3DG's (``pymem3dg``, Zhu, Lee & Rangamani 2022) bending energy and force on a fixed
P1 connectivity, in its own units (2 K_b int H^2: with K_b = kappa_b our E_b is half of it)."""

from __future__ import annotations

import numpy as np

#: Mem3DG energy and force per ours (E_Mem3DG = 2 K_b int H^2 with K_b = kappa_b).
MEM3DG_FACTOR = 2.0
KAPPA_B = 1.0


class Mem3DGBending:
    """Mem3DG bending energy and force (its own units: 2 K_b int H^2) on a fixed connectivity."""

    def __init__(self, x: np.ndarray, cells: np.ndarray, kb: float = KAPPA_B) -> None:
        import pymem3dg as dg

        faces = np.ascontiguousarray(cells, dtype=np.uint64)
        verts = np.ascontiguousarray(x, dtype=float)
        self.geometry = dg.Geometry(faces, verts)  # the System keeps a reference: hold it
        p = dg.Parameters()
        # per-vertex K_b = Kb + Kbc * phi and H0 = H0c * phi with the protein density phi = 1;
        # Mem3DG asks homogeneous membranes to use Kbc (it warns about Kb != 0)
        p.bending.Kb = 0.0
        p.bending.Kbc = kb
        p.bending.H0c = 0.0
        p.variation.isShapeVariation = True
        self.system = dg.System(self.geometry, p)
        self.system.initialize(ifMutateMesh=False)
        # geometry-central keeps the input numbering; make sure of it
        if not (np.array_equal(self.geometry.getFaceMatrix().astype(np.int64), cells)
                and np.allclose(self.geometry.getVertexMatrix(), verts, rtol=0, atol=1e-15)):
            raise RuntimeError("Mem3DG renumbered the mesh")

    def evaluate(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """(energy, force (n, 3)) at vertex positions ``x``, Mem3DG units."""
        self.geometry.setInputVertexPositions(np.ascontiguousarray(x, dtype=float))
        self.system.updateConfigurations()
        self.system.computeConservativeForcing()
        self.system.computeTotalEnergy()
        energy = float(self.system.getEnergy().spontaneousCurvatureEnergy)
        force = np.array(self.system.getForces().getSpontaneousCurvatureForceVec())
        return energy, force

    def curvature(self) -> tuple[np.ndarray, np.ndarray]:
        """Integrated mean curvature and barycentric dual area per vertex (current shape)."""
        g = self.geometry
        return np.array(g.getVertexMeanCurvatures()), np.array(g.getVertexDualAreas())
