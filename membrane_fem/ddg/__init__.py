"""Discrete-differential-geometry (DDG) Stokes baseline of the membrane model (numpy/scipy only).

An independent, mesh-based discretisation of the same physical model as the FEniCSx solver, in
the style of Zhu, Saintillan & Chern (JFM 2025) and Mem3DG: flat P1 triangles, the discrete
Rayleighian assembled face by face, explicit (forward Euler) time stepping. It imports no dolfinx.
See ``docs/ddg.md`` for the formulas and the measured accuracy.

Units and conventions (as ``docs/formulation.md``):
    * R = kappa_b = mu = 1 by default; time in t_c = mu R^2 / kappa_b.
    * Meshes are closed and consistently oriented with **outward** face normals
      (``meshes.sphere.sphere_arrays(n, 1)`` is; a reversed mesh is flipped on construction).
    * E_b = kappa_b * int H^2 dA with H the *mean* of the principal curvatures (unit sphere:
      H = 1, E_b = 4 pi; half of Mem3DG's 2 K_b int H^2).
    * E_p = [p] V with [p] = p_out - p_in = 16 pi Gamma kappa_b / R^3; Gamma > 0 deflates.
    * lambda is the multiplier of the area constraint and enters the Rayleighian as
      -sum lambda * (area-weighted divergence), the sign of the FEM's assembled system
      (``-(lambda, div_G w)``). The constraint force is then +lambda grad A, so lambda is minus
      the physical surface tension: on the sphere under [p] > 0 it is lambda = +[p] R / 2
      (a compression; ``tests/test_ddg.py``).

Modules:
    * :mod:`membrane_fem.ddg.operators`: the discrete geometry, energies, exact gradients and
      operator matrices of a closed P1 surface (:class:`DDGSurface`).
    * :mod:`membrane_fem.ddg.model`: the Onsager saddle-point solve and the forward-Euler step
      (:class:`DDGMembrane`, :class:`Flow`).
    * :mod:`membrane_fem.ddg.timeloop`: scenes and the time loop (:func:`run_scene`).
    * :mod:`membrane_fem.ddg.runs`: measurements made of runs (:func:`stability_limit`,
      :func:`linear_mode_rate`).
"""

from membrane_fem.ddg.model import DDGMembrane, Flow
from membrane_fem.ddg.operators import DDGSurface, edge_topology, pressure_jump
from membrane_fem.ddg.runs import linear_mode_rate, stability_limit
from membrane_fem.ddg.timeloop import (
    COLUMNS,
    SCENE_DEFAULTS,
    STABILITY_C,
    resolve_scene,
    run_scene,
    scene_mesh,
    write_timeseries,
)

__all__ = ["COLUMNS", "SCENE_DEFAULTS", "STABILITY_C", "DDGMembrane", "DDGSurface", "Flow",
           "edge_topology", "linear_mode_rate", "pressure_jump", "resolve_scene", "run_scene",
           "scene_mesh", "stability_limit", "write_timeseries"]
