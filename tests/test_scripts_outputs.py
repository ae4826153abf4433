"""No script in scripts/ overwrites a tracked file unless it is told to.

Figures and tables under docs/ are tracked; a script writes there only when its output path is
given on the command line (``--out docs/figures/x.png``, ``--json docs/benchmarks/x.json``, ...).
Every default output is under results/ (gitignored). Checked statically, by parsing each script
and each library module that holds a figure, benchmark or sweep driver (:data:`DRIVERS`: the
scripts' flags are passed to these) with ``ast`` (nothing is run):

1. the default of every ``add_argument`` whose option is an output (:data:`OUTPUT_FLAGS`, told
   apart from inputs by name) must be None or a path under results/;
2. any other option whose default points into docs/ must be a known input, one the script only
   reads (:data:`DOCS_INPUTS`); a new one must be classified there, or moved to results/;
3. no write in the script (``.write_text``, ``.write_bytes``, ``savefig``, ``open(..., "w")``,
   ``np.save*``, ``shutil.copy*``, ``imageio`` writers) has a path that, following module
   constants, local names, function defaults and the ``args.X`` defaults, can be in docs/.

Paths are followed symbolically: ``Path(__file__).resolve().parents[k]`` is the folder k + 1
levels above the file (the repository root for a script with k = 1, for a driver module in
membrane_fem/figures/ with k = 2), ``/`` joins, ``a or b`` and ``a if c else b`` may be either,
and anything else (a run folder from the command line, a function parameter without default) is
unknown and not checked.
"""

from __future__ import annotations

import ast
import posixpath
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "scripts").glob("*.py"))
#: The library modules behind the scripts: figure, benchmark and sweep drivers.
DRIVERS = sorted([*(ROOT / "membrane_fem" / "figures").glob("*.py"),
                  *(ROOT / "membrane_fem" / "bench").glob("*.py"),
                  ROOT / "membrane_fem" / "sweep.py"])

#: Options that name a file or folder a script writes.
OUTPUT_FLAGS = frozenset({"--out", "--json", "--figure", "--series", "--png", "--doc", "--movie",
                          "--table", "--csv", "--output", "--fig"})
#: Options whose default is in docs/ and that the script only reads: (script, option).
DOCS_INPUTS = frozenset({("fig_timescales.py", "--tb"), ("fig_timescales.py", "--ts"),
                         ("fig_timescales.py", "--tf"), ("fig_timescales.py", "--tf-mesh"),
                         ("fig_tb.py", "--sweeps"), ("work_precision.py", "--keep")})
#: Methods of a path that write it, and functions whose first argument is written.
WRITE_METHODS = frozenset({"write_text", "write_bytes", "touch"})
WRITE_FUNCTIONS = frozenset({"savefig", "save", "savez", "savez_compressed", "savetxt",
                             "mimsave", "imwrite", "get_writer", "write_msh"})
UNKNOWN = None


def _in_docs(path: str | None) -> bool:
    return path is not None and (path == "docs" or path.startswith("docs/"))


class _Paths:
    """Symbolic values of path expressions in one script (strings relative to the root)."""

    def __init__(self, tree: ast.Module, name: str, path: str):
        self.name = name
        self.path = path
        self.names: dict[str, list[ast.expr]] = {}
        self.defaults: dict[str, list[ast.expr]] = {}
        self.options: list[tuple[str, ast.expr | None, ast.Call]] = []
        for node in ast.walk(tree):
            if isinstance(node, ast.Assign):
                for target in node.targets:
                    if isinstance(target, ast.Name):
                        self.names.setdefault(target.id, []).append(node.value)
            elif isinstance(node, ast.AnnAssign | ast.NamedExpr) and node.value is not None:
                if isinstance(node.target, ast.Name):
                    self.names.setdefault(node.target.id, []).append(node.value)
            elif isinstance(node, ast.FunctionDef):
                a = node.args
                pos = a.posonlyargs + a.args
                for arg, default in zip(pos[len(pos) - len(a.defaults):], a.defaults,
                                        strict=True):
                    self.names.setdefault(arg.arg, []).append(default)
                for arg, default in zip(a.kwonlyargs, a.kw_defaults, strict=True):
                    if default is not None:
                        self.names.setdefault(arg.arg, []).append(default)
            elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                  and node.func.attr == "add_argument"):
                flags = [a.value for a in node.args
                         if isinstance(a, ast.Constant) and isinstance(a.value, str)]
                if not flags:
                    continue
                default = next((k.value for k in node.keywords if k.arg == "default"), None)
                dest = next((k.value.value for k in node.keywords if k.arg == "dest"
                             and isinstance(k.value, ast.Constant)), None)
                longs = [f for f in flags if f.startswith("--")]
                dest = dest or (longs[0] if longs else flags[0]).lstrip("-").replace("-", "_")
                if default is not None:
                    self.defaults.setdefault(dest, []).append(default)
                for flag in flags:
                    self.options.append((flag, default, node))

    def values(self, node: ast.expr | None, depth: int = 0) -> list[str | None]:
        """The strings ``node`` may evaluate to (UNKNOWN where not known)."""
        if node is None or depth > 25:
            return [UNKNOWN]
        v = lambda n: self.values(n, depth + 1)  # noqa: E731
        if isinstance(node, ast.Constant):
            return [node.value if isinstance(node.value, str) else UNKNOWN]
        if isinstance(node, ast.Name):
            if node.id == "__file__":
                return [self.path]
            found = self.names.get(node.id)
            return [x for n in found for x in v(n)] if found else [UNKNOWN]
        if isinstance(node, ast.JoinedStr):
            out = [""]
            for part in node.values:
                if isinstance(part, ast.Constant):
                    out = [s + str(part.value) for s in out]
                else:
                    inner = v(part.value)
                    out = [s + (i if i is not None else "{}") for s in out for i in inner]
            return out
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div | ast.Add):
            out = []
            for a in v(node.left):
                for b in v(node.right):
                    if a is None or b is None:
                        out.append(UNKNOWN)
                    elif isinstance(node.op, ast.Add):
                        out.append(a + b)
                    else:
                        out.append(posixpath.normpath(posixpath.join(a, b)) if a else b)
            return out
        if isinstance(node, ast.BoolOp):
            return [x for n in node.values for x in v(n)]
        if isinstance(node, ast.IfExp):
            return v(node.body) + v(node.orelse)
        if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Attribute) \
                and node.value.attr == "parents" and isinstance(node.slice, ast.Constant):
            up = int(node.slice.value) + 1
            return [None if p is None else _up(p, up) for p in v(node.value.value)]
        if isinstance(node, ast.Attribute):
            if node.attr == "parent":
                return [None if p is None else _up(p, 1) for p in v(node.value)]
            if isinstance(node.value, ast.Name) and node.value.id == "args":
                found = self.defaults.get(node.attr)
                return [x for n in found for x in v(n)] if found else [UNKNOWN]
            return [UNKNOWN]
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name) and f.id in ("Path", "str") and len(node.args) == 1:
                return v(node.args[0])
            if isinstance(f, ast.Attribute) and f.attr in ("resolve", "absolute", "expanduser"):
                return v(f.value)
            if isinstance(f, ast.Attribute) and f.attr == "with_suffix" and node.args:
                return [None if p is None or s is None else posixpath.splitext(p)[0] + s
                        for p in v(f.value) for s in v(node.args[0])]
        return [UNKNOWN]

    def written(self, tree: ast.Module) -> list[tuple[int, ast.expr]]:
        """(line, path expression) of every write the script makes."""
        out = []
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call):
                continue
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if isinstance(f, ast.Attribute) and name in WRITE_METHODS:
                out.append((node.lineno, f.value))
            elif isinstance(f, ast.Attribute) and name == "open" and _write_mode(node, 0):
                out.append((node.lineno, f.value))  # Path.open("w")
            elif name == "open" and isinstance(f, ast.Name) and node.args \
                    and _write_mode(node, 1):
                out.append((node.lineno, node.args[0]))
            elif name in WRITE_FUNCTIONS and node.args:
                out.append((node.lineno, node.args[0]))
            elif name in ("copy", "copy2", "copyfile", "copytree", "move") and \
                    len(node.args) >= 2:
                out.append((node.lineno, node.args[1]))
        return out


def _up(path: str, n: int) -> str:
    for _ in range(n):
        path = posixpath.dirname(path)
    return path


def _write_mode(call: ast.Call, index: int) -> bool:
    mode = call.args[index] if len(call.args) > index else next(
        (k.value for k in call.keywords if k.arg == "mode"), None)
    return isinstance(mode, ast.Constant) and isinstance(mode.value, str) \
        and any(c in mode.value for c in "wax")


def problems(source: str, name: str, path: str | None = None) -> list[str]:
    """What in the script ``name`` (its ``source``; ``path``: its file relative to the root,
    default scripts/``name``) writes into docs/ by default."""
    tree = ast.parse(source)
    paths = _Paths(tree, name, path or f"scripts/{name}")
    found = []
    for flag, default, call in paths.options:
        values = [p for p in paths.values(default) if p is not None] if default is not None \
            else []
        docs = [p for p in values if _in_docs(p)]
        if flag in OUTPUT_FLAGS:
            bad = [p for p in values if not p.startswith("results/")]
            if bad:
                found.append(f"{name}:{call.lineno}: output {flag} defaults to {bad[0]} "
                             "(must be None or under results/)")
        elif docs and (name, flag) not in DOCS_INPUTS:
            found.append(f"{name}:{call.lineno}: {flag} defaults to {docs[0]}: if it is only "
                         "read add it to DOCS_INPUTS, else move the default under results/")
    for line, expr in paths.written(tree):
        docs = [p for p in paths.values(expr) if _in_docs(p)]
        if docs:
            found.append(f"{name}:{line}: writes {docs[0]} unless told otherwise")
    return found


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_no_default_output_in_docs(script):
    assert problems(script.read_text(), script.name) == []


@pytest.mark.parametrize("module", DRIVERS, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_default_output_of_a_driver_in_docs(module):
    rel = str(module.relative_to(ROOT))
    assert problems(module.read_text(), module.name, rel) == []


def test_the_drivers_are_found():
    names = {str(p.relative_to(ROOT)) for p in DRIVERS}
    assert {"membrane_fem/figures/folding.py", "membrane_fem/bench/adaptive.py",
            "membrane_fem/sweep.py"} <= names


def test_results_is_ignored():
    assert "results/" in (ROOT / ".gitignore").read_text().split()


HEAD = 'from pathlib import Path\nimport argparse\nROOT = Path(__file__).resolve().parents[1]\n'


@pytest.mark.parametrize("body", [
    'ap = argparse.ArgumentParser()\n'
    'ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" / "x.png")\n',
    'ap = argparse.ArgumentParser()\n'
    'ap.add_argument("--out", type=Path, default=Path("docs/benchmarks/x.json"))\n',
    'ap = argparse.ArgumentParser()\nap.add_argument("-o", "--json", default="out.json")\n',
    'B = ROOT / "docs" / "benchmarks"\nap = argparse.ArgumentParser()\n'
    'ap.add_argument("--summary", type=Path, default=B / "x.json")\n',
    'OUT = ROOT / "docs" / "benchmarks" / "x.json"\ndef main():\n    OUT.write_text("{}")\n',
    'def main(name):\n    fig.savefig(ROOT / "docs" / "figures" / f"g_{name}.png")\n',
    'def main(args):\n    out = args.out or ROOT / "docs" / "figures" / "p.png"\n'
    '    with open(out, "w") as f:\n        f.write("")\n',
    'ap = argparse.ArgumentParser()\nap.add_argument("--png", default=None)\n'
    'args = ap.parse_args()\nDOC = ROOT / "docs" / "robustness.md"\n'
    'def write(doc=DOC):\n    doc.write_text("")\n',
])
def test_the_check_finds_a_reintroduced_default(body):
    assert problems(HEAD + body, "example.py"), body


@pytest.mark.parametrize("body", [
    'ap = argparse.ArgumentParser()\n'
    'ap.add_argument("--figure", type=Path, default=ROOT / "results" / "figures" / "x.png")\n'
    'ap.add_argument("--json", type=Path, default=None)\n',
    'CORE = ROOT / "docs" / "benchmarks" / "core.json"\ndef main():\n'
    '    print(CORE.read_text())\n',
    'B = ROOT / "docs" / "benchmarks"\nap = argparse.ArgumentParser()\n'
    'ap.add_argument("--tb", type=Path, default=B / "t.json")\n',
])
def test_the_check_accepts_results_and_inputs(body):
    name = "fig_timescales.py"  # its --tb is a known input
    assert problems(HEAD + body, name) == []


LIBRARY_HEAD = 'from pathlib import Path\nROOT = Path(__file__).resolve().parents[2]\n'


def test_the_check_follows_a_driver_modules_root():
    """In membrane_fem/figures/x.py, parents[2] is the root: a default figure under its
    docs/ is found, one under results/ is not."""
    where = "membrane_fem/figures/example.py"
    bad = 'def main(out=None):\n    fig.savefig(out or ROOT / "docs" / "figures" / "x.png")\n'
    good = 'def main(out=None):\n    fig.savefig(out or ROOT / "results" / "figures" / "x.png")\n'
    assert problems(LIBRARY_HEAD + bad, "example.py", where)
    assert problems(LIBRARY_HEAD + good, "example.py", where) == []
