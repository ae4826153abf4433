"""Import order for the FEniCSx stack.

The ``dolfinx-solver-real`` wheel must be imported before ``dolfinx``/``petsc4py`` (it orders
``mpi4py.MPI`` ahead of the compiled bindings). Where dolfinx comes from elsewhere (conda, a
distribution build) the import is skipped. Every module of this project that needs dolfinx imports
this one first; the CLI calls :func:`init_petsc` before anything imports dolfinx so that PETSc
options given on the command line (``-mf_stokes_...``) are seen.
"""

from __future__ import annotations

try:  # pragma: no cover - depends on how dolfinx was installed
    import dolfinx_solver  # noqa: F401
except ImportError:  # dolfinx from conda / a source build
    pass


def init_petsc(argv: list[str]) -> None:
    """Initialise petsc4py with command-line options (before dolfinx is imported)."""
    import petsc4py

    petsc4py.init(argv)


def require_dolfinx() -> None:
    """Refuse a dolfinx older than 0.11 (e.g. Debian's python3-dolfinx 0.5)."""
    import dolfinx

    if tuple(int(p) for p in dolfinx.__version__.split(".")[:2]) < (0, 11):
        raise ImportError(
            f"membrane-fem needs dolfinx >= 0.11, found {dolfinx.__version__} at "
            f"{dolfinx.__file__} (Debian's python3-dolfinx is too old; use the project's venv)")
