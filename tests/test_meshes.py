"""meshes/: vertex-count presets, orientation and the refusal of bad surfaces."""

from __future__ import annotations

import numpy as np
import pytest

from meshes.check import MeshError, check_closed_oriented, signed_volume
from meshes.sphere import PRESETS, sphere_arrays


@pytest.mark.parametrize("name", ["coarse", "paper", "fine"])
def test_presets_hit_vertex_count(name):
    target = PRESETS[name]
    x, cells = sphere_arrays(target, order=2)
    nverts = len(np.unique(cells[:, :3]))
    assert abs(nverts / target - 1) <= 0.03
    # corner nodes first, all nodes on the unit sphere, outward
    assert np.unique(cells[:, :3]).max() == nverts - 1
    assert np.allclose(np.linalg.norm(x, axis=1), 1.0, atol=1e-12)
    assert signed_volume(x, cells[:, :3]) > 4.0


def test_order1_and_order2_share_vertices():
    x1, c1 = sphere_arrays(412, order=1)
    x2, c2 = sphere_arrays(412, order=2)
    assert c1.shape[1] == 3 and c2.shape[1] == 6
    assert len(np.unique(c1)) == len(np.unique(c2[:, :3]))


def _octahedron():
    x = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    t = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                  [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    return x, t


def test_octahedron_passes():
    check_closed_oriented(*_octahedron())


def test_open_surface_refused():
    x, t = _octahedron()
    with pytest.raises(MeshError, match="open surface"):
        check_closed_oriented(x, t[:-1])


def test_flipped_face_refused():
    x, t = _octahedron()
    t = t.copy()
    t[3] = t[3, [0, 2, 1]]
    with pytest.raises(MeshError, match="inconsistent orientation"):
        check_closed_oriented(x, t)


def test_inward_refused():
    x, t = _octahedron()
    with pytest.raises(MeshError, match="inward"):
        check_closed_oriented(x, t[:, [0, 2, 1]])


def test_non_manifold_refused():
    x, t = _octahedron()
    # a fin: a ninth face sharing edge (0, 2) with two others
    x = np.vstack([x, [[0.5, 0.5, 0.5]]])
    t = np.vstack([t, [[0, 2, 6]]])
    with pytest.raises(MeshError, match="non-manifold"):
        check_closed_oriented(x, t)
