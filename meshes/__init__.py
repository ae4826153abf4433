"""Surface meshes for membrane-fem: gmsh spheres by vertex count, mesh files, checks."""

from meshes.check import MeshError, check_closed_oriented
from meshes.sphere import PRESETS, sphere_arrays

__all__ = ["PRESETS", "MeshError", "check_closed_oriented", "sphere_arrays"]
