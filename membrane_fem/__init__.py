"""membrane-fem: FEniCSx surface-Stokes dynamics of lipid vesicles under osmotic shock.

Units: R = kappa_b = mu = 1; time t_c = mu R^2 / kappa_b; Gamma = [p] R^3 / (16 pi kappa_b).
"""

import os as _os

# One BLAS/OpenMP thread per process unless the user says otherwise: runs use one MPI rank per
# core, and threaded BLAS next to other ranks (or other jobs) is up to 10x slower (measured on
# the spectral fit, docs/benchmarks). Effective when membrane_fem is imported before numpy (the
# membrane-fem command; ./mf sets it for scripts too).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
