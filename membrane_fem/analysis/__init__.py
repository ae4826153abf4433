"""Regimes of a collapse run from its time series: buckling, smoothing, folding.

Definitions (docs/analysis.md):

- ``t_b`` (end of buckling): the first time a face is flagged for contact, i.e. two sheets come
  within ``contact.flag_distance`` of each other (``contact_flagged > 0``); the paper's "duration
  of membrane collapse prior to self-contact".
- ``t_s`` (end of smoothing): after the peak of E_b (which follows t_b), the first time from
  which the bending power |dE_b/dt| (running median over ``window`` rows) stays below
  ``fraction`` of its largest value after that peak until the end of the run (for at least
  ``window`` rows). Smoothing releases the stored bending energy in spikes; in
  folding E_b decays slowly. None if the run ends before that.
- ``t_cup`` (end of smoothing, shape detector): the first frame after the most asymmetric one
  since t_b at which the shape is an axisymmetric cup, i.e. the two principal moments
  perpendicular to the symmetry axis differ by at most ``CUP_SPREAD`` (2%) of their mean (the
  paper: "at the end of the smoothing stage, the membrane approaches an axisymmetric cup").
- the power budget's closure: max |residual| / max D over the run; its integral form (the
  energies' changes against their integrated rates) in :func:`budget_integral`.

Units: time in t_c, energies in kappa_b, powers in kappa_b / t_c.

Modules: :mod:`~membrane_fem.analysis.series` (run-folder readers, the detectors on the time
series, the budget), :mod:`~membrane_fem.analysis.surface` (principal moments, the rim),
:mod:`~membrane_fem.analysis.neck` (the neck radius, t_cup, t_f, neck crossings),
:mod:`~membrane_fem.analysis.fits` (power laws, Richardson and two-mesh extrapolation, limits
over steps and tolerances), :mod:`~membrane_fem.analysis.mesh_convergence` (a case's folding
times over several meshes). The names below are those of the detectors, importable from here.
"""

from membrane_fem.analysis.neck import (
    CUP_SPREAD,
    cup_time,
    folding_time,
    frame_neck,
    neck_radius,
    neck_series,
)
from membrane_fem.analysis.series import (
    buckling_time,
    budget_closure,
    budget_integral,
    frame_files,
    read_timeseries,
    regimes,
    running_median,
    smoothing_end,
)
from membrane_fem.analysis.surface import (
    flat_surface,
    moment_spread,
    rim,
    rim_curve,
    rim_loops,
    surface_rim,
    symmetry_axis,
    volume_centroid,
)

__all__ = ["CUP_SPREAD", "budget_closure", "budget_integral", "buckling_time", "cup_time",
           "flat_surface", "folding_time", "frame_files", "frame_neck", "moment_spread",
           "neck_radius", "neck_series", "read_timeseries", "regimes", "rim", "rim_curve",
           "rim_loops", "running_median", "smoothing_end", "surface_rim", "symmetry_axis",
           "volume_centroid"]
