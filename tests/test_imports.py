"""The import structure of membrane_fem, meshes and forms, read from the source with ``ast``.

- The module-level imports between these packages form no cycle.
- Project modules are imported at module level; the few imports inside functions are listed in
  ``DEFERRED`` with their reason (an entry that no longer occurs fails too, so the list stays
  exact).
- meshes/ and forms/ import nothing from membrane_fem (membrane_fem builds on them).
- The numpy-only modules (``LIGHT``) load neither dolfinx nor PETSc.
- Every module imports on its own in a fresh interpreter (``-m slow``: one process per module).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("membrane_fem", "meshes", "forms")

#: Imports of project modules inside functions: importing module -> (imported modules, reason).
DEFERRED: dict[str, tuple[set[str], str]] = {
    "membrane_fem.cli": (
        {"membrane_fem.plot", "membrane_fem._backend", "membrane_fem.scene",
         "membrane_fem.checkpoint", "membrane_fem.log", "membrane_fem.output",
         "membrane_fem.simulation", "membrane_fem.events", "membrane_fem.resume",
         "meshes.check"},
        "the entry point imports nothing of the package at start: `membrane-fem plot` runs "
        "without PETSc and MPI (tests/test_plot.py), and PETSc options from the command line "
        "reach petsc4py.init before dolfinx is imported"),
}

#: Modules that must not load dolfinx, basix or petsc4py (numpy/scipy/ufl only): the DDG
#: baseline, the analysis of run folders and `membrane-fem plot`, the meshes and the forms.
LIGHT = ("membrane_fem.ddg", "membrane_fem.analysis", "membrane_fem.plot",
         "membrane_fem.pictures", "membrane_fem.intersect", "membrane_fem.spectral",
         "membrane_fem.scene", "meshes", "meshes.shapes", "meshes.harmonics", "meshes.sphere",
         "meshes.io", "meshes.check", "forms.bending", "forms.dissipation", "forms.geometry",
         "forms.incompressibility", "forms.pressure")
HEAVY = ("dolfinx", "basix", "petsc4py")


def project_modules() -> dict[str, Path]:
    """Module name -> source file of every module of the packages (a package directory shadows
    a module file of the same name, as in Python's import system)."""
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT)
            if not all((ROOT / Path(*rel.parts[:k]) / "__init__.py").is_file()
                       for k in range(1, len(rel.parts))):
                continue  # not inside a package
            if path.name != "__init__.py" and (path.with_suffix("") / "__init__.py").is_file():
                continue
            parts = rel.with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


MODULES = project_modules()


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def imports(name: str) -> list[tuple[str, int, bool]]:
    """(imported name, line, inside a function) of every import statement of module ``name``,
    with relative imports made absolute and ``from p import m`` giving ``p.m`` when m is a
    module. Imports under ``if TYPE_CHECKING:`` are not run and are left out."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: list[tuple[str, int, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for sub in child.orelse:
                    visit(sub, in_function)
                continue
            if isinstance(child, ast.Import):
                out.extend((a.name, child.lineno, in_function) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    up = package.split(".")[: len(package.split(".")) - child.level + 1]
                    base = ".".join(up + ([base] if base else []))
                for a in child.names:
                    full = f"{base}.{a.name}"
                    out.append((full if full in MODULES else base, child.lineno, in_function))
            visit(child, in_function or isinstance(
                child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    visit(ast.parse(path.read_text(), filename=str(path)), False)
    return out


def project_target(imported: str) -> str | None:
    """The project module an imported name refers to (the longest prefix that is one)."""
    parts = imported.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in MODULES:
            return ".".join(parts[:k])
    return None


def module_graph() -> dict[str, set[str]]:
    """Module-level imports between project modules."""
    graph: dict[str, set[str]] = {}
    for name in MODULES:
        targets = {project_target(i) for i, _, in_function in imports(name) if not in_function}
        graph[name] = {t for t in targets if t is not None and t != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the directed graph as [a, b, ..., a], or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def dfs(u: str) -> list[str] | None:
        state[u] = 1
        path.append(u)
        for v in sorted(graph.get(u, ())):
            if state.get(v) == 1:
                return path[path.index(v):] + [v]
            if v not in state:
                found = dfs(v)
                if found:
                    return found
        state[u] = 2
        path.pop()
        return None

    for u in sorted(graph):
        if u not in state:
            found = dfs(u)
            if found:
                return found
    return None


def test_the_scan_sees_the_packages():
    """The scan finds the modules and resolves the kinds of import the code uses."""
    for name in ("membrane_fem.geometry", "membrane_fem.ddg", "membrane_fem.ddg.model",
                 "meshes.harmonics", "forms.bending"):
        assert name in MODULES
    graph = module_graph()
    assert "membrane_fem.geometry" in graph["membrane_fem.checkpoint"]  # from p.m import x
    assert "membrane_fem.spectral" in graph["membrane_fem.ddg.timeloop"]  # from p import m
    assert "forms.bending" in graph["membrane_fem.solver"]  # import p.m as x
    assert "membrane_fem.ddg.model" in graph["membrane_fem.ddg"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_no_import_cycle():
    cycle = find_cycle(module_graph())
    assert cycle is None, "module-level import cycle: " + " -> ".join(cycle)


def test_project_imports_are_at_module_level():
    found: dict[str, set[str]] = {}
    lines: dict[tuple[str, str], int] = {}
    for name in MODULES:
        for imported, line, in_function in imports(name):
            target = project_target(imported)
            if in_function and target is not None:
                found.setdefault(name, set()).add(target)
                lines.setdefault((name, target), line)
    extra = sorted(f"{MODULES[m].relative_to(ROOT)}:{lines[m, t]} imports {t} in a function"
                   for m, ts in found.items() for t in ts - DEFERRED.get(m, (set(), ""))[0])
    assert not extra, "move these imports to module level (or list them in DEFERRED): " + \
        "; ".join(extra)
    stale = sorted(f"{m} -> {t}" for m, (ts, _) in DEFERRED.items()
                   for t in ts - found.get(m, set()))
    assert not stale, "DEFERRED lists imports that no longer occur: " + ", ".join(stale)


def test_meshes_and_forms_do_not_import_membrane_fem():
    bad = sorted(f"{MODULES[name].relative_to(ROOT)}:{line} imports {imported}"
                 for name in MODULES if name.split(".")[0] in ("meshes", "forms")
                 for imported, line, _ in imports(name)
                 if imported.split(".")[0] == "membrane_fem")
    assert not bad, "; ".join(bad)


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_light_modules_load_no_dolfinx():
    """Importing all of LIGHT in one interpreter loads none of HEAVY, so none of them does."""
    assert set(LIGHT) <= set(MODULES)
    code = (f"import importlib, sys\nfor m in {LIGHT!r}:\n    importlib.import_module(m)\n"
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))")
    r = _run(code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", f"loaded: {r.stdout.strip()}"


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(MODULES))
def test_module_imports_on_its_own(name):
    r = _run(f"import {name}")
    assert r.returncode == 0, r.stderr
