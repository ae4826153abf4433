"""Self-intersection diagnostics (membrane_fem/intersect.py, libigl triangle-triangle tests)."""

import numpy as np

from membrane_fem.intersect import flat_triangles, self_intersections
from meshes.sphere import sphere_arrays
from sheets import two_sheets


def test_sphere_has_none():
    x, c = sphere_arrays(800, 2)
    assert len(self_intersections(x, c)) == 0
    assert flat_triangles(c).shape == (4 * len(c), 3)


def test_cap_pushed_through_the_far_side_is_found():
    """Fold the top cap down through the bottom of the sphere: the crossing is detected."""
    x, c = sphere_arrays(800, 2)
    top = x[:, 2] > 0.6
    x[top, 2] = 0.6 - 6.0 * (x[top, 2] - 0.6)
    hits = self_intersections(x, c)
    assert len(hits) > 10
    tri = flat_triangles(c)
    zc = x[tri[hits]][..., 2].mean(axis=(1, 2))  # crossing is near the bottom of the sphere
    assert np.all(zc < -0.5)


def test_sheets_crossing_and_apart():
    x, c = two_sheets(8, 1.0, 0.05, order=2)
    assert len(self_intersections(x, c)) == 0
    x2 = x.copy()
    upper = x2[:, 2] > 0
    x2[upper, 2] -= 0.2 * np.cos(np.pi * x2[upper, 0]) ** 2  # dip the upper sheet through
    assert len(self_intersections(x2, c)) > 0
    assert len(self_intersections(x2, c, limit=3)) == 3
