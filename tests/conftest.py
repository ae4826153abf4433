"""Shared helpers: small scenes run in-process, cached per test session."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from membrane_fem import _backend  # noqa: F401


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long convergence runs (not in the default run)")


def fit_slope(h, err, last: int = 3) -> float:
    """Slope of log(err) against log(h) over the ``last`` finest levels."""
    h, err = np.asarray(h, float)[-last:], np.asarray(err, float)[-last:]
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


@functools.lru_cache(maxsize=None)
def run_mode(l: int, gamma: float, dt: float, vertices: int, nsteps: int,
             amplitude: float = 1e-4, curvature_degree: int = 2,
             redistribute: bool = False, scheme: str = "euler") -> tuple:
    """Run a single-mode scene in-process; returns (t, amplitude, residual/D, area_drift) rows."""
    from membrane_fem import scene as sc
    from membrane_fem.run import Simulation

    s = sc.load({"gamma": gamma,
                 "initial": {"kind": "mode", "l": l, "amplitude": amplitude},
                 "time": {"dt": dt, "t_end": dt * nsteps, "scheme": scheme},
                 "output": {"shapes": False},
                 "bending": {"curvature_degree": curvature_degree},
                 "mesh": {"vertices": vertices, "redistribute": redistribute}})
    rows = Simulation(s).run(None, progress=False)
    t = np.array([r["t"] for r in rows])
    a = np.array([r["mode_amplitude"] for r in rows])
    res = np.array([abs(r["residual"]) / r["D"] for r in rows])
    drift = np.array([r["area_drift"] for r in rows])
    return t, a, res, drift


def mode_rate(l, gamma, dt, vertices, nsteps, skip, **kw) -> float:
    from membrane_fem.spectral import fit_rate

    t, a, _, _ = run_mode(l, gamma, dt, vertices, nsteps, **kw)
    return fit_rate(t[skip:], a[skip:])


@pytest.fixture
def comm():
    from mpi4py import MPI

    return MPI.COMM_WORLD
