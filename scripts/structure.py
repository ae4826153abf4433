"""Code structure as JSON: longest function and module, lines in scripts/, import cycles.

Reads the sources with ``ast`` (nothing is imported): every function and method of membrane_fem/,
forms/ and meshes/ (lines from ``def`` to its last line, docstring included), every module's line
count, the lines of scripts/*.py, and the cycles (depth-first search) of the module-level
imports between the modules of those packages (``from p import m`` counts as p.m when m is a
module). ``over`` lists the functions over 80 and the modules over 600 lines.

Usage: ./mf python scripts/structure.py
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("membrane_fem", "forms", "meshes")


def modules() -> dict[str, Path]:
    """Module name -> file (a package's name for its __init__.py)."""
    out = {}
    for path in sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def imports(tree: ast.Module, mods: dict[str, Path]) -> set[str]:
    """The project modules imported at module level (not inside a function or class)."""
    found = set()
    for node in tree.body:
        names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                 [f"{node.module}.{a.name}" for a in node.names]
                 if isinstance(node, ast.ImportFrom) and node.module and not node.level else [])
        for name in names:
            parts = name.split(".")
            hit = next((".".join(parts[:k]) for k in range(len(parts), 0, -1)
                        if ".".join(parts[:k]) in mods), None)
            if hit:
                found.add(hit)
    return found


def functions(node: ast.AST, prefix: str) -> list[tuple[int, str]]:
    """(lines, qualified name) of every function and method under ``node``."""
    out = []
    for child in ast.iter_child_nodes(node):
        name = f"{prefix}.{getattr(child, 'name', '')}"
        if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
            out.append((child.end_lineno - child.lineno + 1, name))
        out += functions(child, name if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef
                                                   | ast.ClassDef) else prefix)
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The cycle closed by every back edge of a depth-first search."""
    state: dict[str, int] = {}
    path: list[str] = []
    out: list[list[str]] = []

    def dfs(u: str) -> None:
        state[u] = 1
        path.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                out.append(path[path.index(v):] + [v])
            elif v not in state:
                dfs(v)
        state[u] = 2
        path.pop()

    for u in sorted(graph):
        if u not in state:
            dfs(u)
    return out


def main() -> None:
    mods = modules()
    funcs, lines, graph = [], {}, {}
    for name, path in mods.items():
        text = path.read_text()
        tree = ast.parse(text)
        lines[name] = len(text.splitlines())
        graph[name] = imports(tree, mods) - {name}
        funcs += functions(tree, name)
    longest_f, longest_m = max(funcs), max((n, m) for m, n in lines.items())
    print(json.dumps({
        "longest_function": {"name": longest_f[1], "lines": longest_f[0]},
        "longest_module": {"name": longest_m[1], "lines": longest_m[0]},
        "over": {"functions": {f: n for n, f in sorted(funcs, reverse=True) if n > 80},
                 "modules": {m: n for m, n in sorted(lines.items()) if n > 600}},
        "scripts_lines": sum(len(p.read_text().splitlines())
                             for p in sorted((ROOT / "scripts").glob("*.py"))),
        "import_cycles": cycles(graph)}, indent=1))


if __name__ == "__main__":
    main()
