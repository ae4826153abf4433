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
    from membrane_fem.linear import mode_rows

    rows = mode_rows(l, gamma, dt, vertices, nsteps, amplitude, scheme=scheme,
                     bending={"curvature_degree": curvature_degree},
                     mesh={"redistribute": redistribute})
    t = np.array([r["t"] for r in rows])
    a = np.array([r["mode_amplitude"] for r in rows])
    res = np.array([abs(r["residual"]) / r["D"] for r in rows])
    drift = np.array([r["area_drift"] for r in rows])
    return t, a, res, drift


@functools.lru_cache(maxsize=None)
def mode_rate(l: int, gamma: float, dt: float, vertices: int, nsteps: int, skip: int,
              amplitude: float = 1e-4, curvature_degree: int = 2,
              redistribute: bool = False, scheme: str = "euler") -> float:
    """The fitted rate of a single-mode run from row ``skip`` on (membrane_fem.linear)."""
    from membrane_fem.linear import mode_rate as rate

    return rate(l, gamma, dt, vertices, nsteps, skip, amplitude, scheme=scheme,
                bending={"curvature_degree": curvature_degree},
                mesh={"redistribute": redistribute})[0]


@pytest.fixture
def comm():
    from mpi4py import MPI

    return MPI.COMM_WORLD
