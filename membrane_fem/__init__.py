"""membrane-fem: FEniCSx surface-Stokes dynamics of lipid vesicles under osmotic shock.

Units: R = kappa_b = mu = 1; time t_c = mu R^2 / kappa_b; Gamma = [p] R^3 / (16 pi kappa_b).

The Python API (membrane_fem/api.py; README.md, "Python"): :func:`load_scene`, :func:`run`,
:func:`resume_run`, :class:`Result`, :class:`Simulation`, the monitor and event parts
(:class:`Monitor`, :class:`Callback`, :class:`StopWhen`), :func:`read_timeseries` and
:class:`RunFailure`. They load on first use, so that ``import membrane_fem.analysis`` (or
``membrane-fem plot``) needs neither dolfinx nor PETSc.
"""

import importlib as _importlib
import os as _os

# One BLAS/OpenMP thread per process unless the user says otherwise: runs use one MPI rank per
# core, and threaded BLAS next to other ranks (or other jobs) is up to 10x slower (measured on
# the spectral fit, docs/benchmarks). Effective when membrane_fem is imported before numpy (the
# membrane-fem command; ./mf sets it for scripts too).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"

#: name -> module of the public API
_API = {"load_scene": "membrane_fem.api", "run": "membrane_fem.api",
        "resume_run": "membrane_fem.api", "Result": "membrane_fem.api",
        "Simulation": "membrane_fem.simulation", "RunFailure": "membrane_fem.state",
        "Monitor": "membrane_fem.monitors", "Callback": "membrane_fem.monitors",
        "StopWhen": "membrane_fem.events", "read_timeseries": "membrane_fem.analysis"}
__all__ = sorted(_API)


def __getattr__(name: str):
    if name in _API:
        return getattr(_importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'membrane_fem' has no attribute {name!r}")
