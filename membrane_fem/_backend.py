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


class option_defaults:
    """``defaults`` in PETSc's options database under ``prefix`` while a solver is configured
    (options the user gave win), removed afterwards so that solvers configured later in the same
    process, with other defaults, are not affected."""

    def __init__(self, prefix: str, defaults: dict) -> None:
        self.prefix, self.defaults = prefix, defaults

    def __enter__(self):
        from petsc4py import PETSc

        opts = PETSc.Options()
        self.added = [k for k in self.defaults if not opts.hasName(self.prefix + k)]
        for k in self.added:
            opts[self.prefix + k] = self.defaults[k]
        return self

    def __exit__(self, *exc) -> None:
        from petsc4py import PETSc

        opts = PETSc.Options()
        for k in self.added:
            opts.delValue(self.prefix + k)


def require_dolfinx() -> None:
    """Refuse a dolfinx older than 0.11 (e.g. Debian's python3-dolfinx 0.5)."""
    import dolfinx

    if tuple(int(p) for p in dolfinx.__version__.split(".")[:2]) < (0, 11):
        raise ImportError(
            f"membrane-fem needs dolfinx >= 0.11, found {dolfinx.__version__} at "
            f"{dolfinx.__file__} (Debian's python3-dolfinx is too old; use the project's venv)")
