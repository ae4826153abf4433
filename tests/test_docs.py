"""Docs, code and tests describe the project as it is; the docs point only at the repository.

1. No words about the project's development history (``HISTORY``: whole words or phrases,
   case-insensitive) in the docs (docs/*.md, README.md), the code (membrane_fem/, forms/,
   meshes/, scripts/) and the tests. Where a listed word means something else, the line is an
   ``EXCEPTIONS`` entry with its reason. The chronology lives in git log.
2. Every path in docs/*.md and README.md that names a file of the repository (``docs/``,
   ``scripts/``, ``membrane_fem/``, ``tests/``, ``forms/``, ``meshes/``; ``*``, ``<name>``, a
   word in capitals such as ``NAME`` and ``{a,b}`` as wildcards) names one that exists, and
   every relative markdown link resolves.
3. The docs name no path under ``results/`` (gitignored run folders) except in a command line:
   a fenced code block, or an inline code span that starts with ``./mf`` or ``mpiexec``. A
   command that writes a run into results/ and one that analyses it are a recipe; a results/
   folder quoted as evidence is not (``RESULTS_EXCEPTIONS``: the scripts' default outputs).

The files are git's: tracked, or new and not ignored (``git ls-files --cached --others
--exclude-standard``), so a results/ folder on this machine never satisfies a link.
"""

from __future__ import annotations

import fnmatch
import re
import subprocess
from pathlib import Path, PurePosixPath

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: History words: a label and its pattern (matched whole-word, case-insensitive).
HISTORY = {
    "session": r"sessions?",
    "last time": r"last time",
    "before/after the fix": r"(?:before|after) the fix",
    "used to (once did)": r"(?<!\bis )(?<!\bare )(?<!\bbe )(?<!\bbeen )(?<!\bbeing )used to",
    "first version": r"first version",
    "earlier runs/versions": r"earlier (?:runs|versions?|studies|code)",
    "was/were changed": r"(?:was|were) changed",
    "commit hash as a date": r"commit [0-9a-f]{7,40}",
}

#: Lines where a listed word is not about history: (file, or None for any file; a substring of
#: the line; the reason).
EXCEPTIONS = [
    ("tests/conftest.py", "cached per test session", "pytest's session: one run of the suite"),
    (None, 'scope="session"', "pytest's fixture scope"),
]

#: This file holds the word list itself.
SELF = "tests/test_docs.py"

#: The text files the history check reads, by folder (docs: the top level only).
CODE_DIRS = ("membrane_fem/", "forms/", "meshes/", "scripts/", "tests/")
TEXT_SUFFIXES = (".py", ".md", ".toml", ".txt", ".cfg", ".ini", ".sh", ".geo")

#: Paths of the repository a doc may name.
REPO_PREFIXES = ("docs", "scripts", "membrane_fem", "tests", "forms", "meshes")

#: results/ paths a doc may name outside a command line: (file, path, reason).
RESULTS_EXCEPTIONS = [
    ("README.md", "results/benchmarks/NAME.json", "the scripts' default output, not evidence"),
    ("README.md", "results/figures/NAME.png", "the scripts' default output, not evidence"),
]


def _git_files() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                             cwd=ROOT, capture_output=True, text=True, timeout=60, check=True)
    except (OSError, subprocess.SubprocessError):
        pytest.skip("not a git checkout: the file list is git's", allow_module_level=True)
    return sorted(f for f in out.stdout.splitlines() if (ROOT / f).is_file())


FILES = _git_files()
FILE_SET = set(FILES)
DOCS = [f for f in FILES if re.fullmatch(r"docs/[^/]+\.md", f)] + \
    [f for f in FILES if f == "README.md"]
HISTORY_FILES = DOCS + [f for f in FILES if f.startswith(CODE_DIRS) and f.endswith(TEXT_SUFFIXES)
                        and f != SELF]

_HISTORY_RE = {label: re.compile(rf"\b{pattern}\b", re.IGNORECASE)
               for label, pattern in HISTORY.items()}


def history_words(path: str, text: str) -> list[str]:
    """``path:line: label: the line`` for every history word of ``text`` not excepted."""
    found = []
    for n, line in enumerate(text.splitlines(), start=1):
        if any((f is None or f == path) and s in line for f, s, _ in EXCEPTIONS):
            continue
        for label, rx in _HISTORY_RE.items():
            if rx.search(line):
                found.append(f"{path}:{n}: {label}: {line.strip()}")
    return found


def _path_tokens(text: str):
    """(line number, path) for each path in ``text`` that starts with a repository folder and is
    not part of a longer path or a URL. A path runs over word characters, ``. / - * < >`` and
    ``{...}`` groups (whose commas it keeps); trailing dots and slashes of prose are dropped,
    except a trailing slash, which names a folder."""
    start = re.compile(rf"(?<![\w./$~-])(?:{'|'.join(REPO_PREFIXES)})/")
    for m in start.finditer(text):
        i, depth = m.start(), 0
        j = m.end()
        while j < len(text):
            c = text[j]
            if c == "{":
                depth += 1
            elif c == "}" and depth:
                depth -= 1
            elif not (c.isalnum() or c in "_./-*<>" or (c == "," and depth)):
                break
            j += 1
        token = text[i:j].rstrip(".")
        yield text.count("\n", 0, i) + 1, token


def _expand(pattern: str) -> list[str]:
    """Globs for a path with ``{a,b}`` groups and placeholders: ``<name>``, or a word in capitals
    (``NAME``, ``PRESET``)."""
    pattern = re.sub(r"<[^>]*>|(?<![A-Za-z])[A-Z][A-Z0-9]{2,}(?![a-z])", "*", pattern)
    m = re.search(r"\{([^{}]*)\}", pattern)
    if not m:
        return [pattern]
    return [g for alt in m.group(1).split(",")
            for g in _expand(pattern[:m.start()] + alt + pattern[m.end():])]


def names_repository_file(path: str) -> bool:
    """Whether ``path`` (relative to the repository root) is a file or folder of the repository,
    or, with wildcards, matches one."""
    path = path.rstrip("/")
    for glob in _expand(path):
        if any(c in glob for c in "*?["):
            if any(fnmatch.fnmatchcase(f, glob) or fnmatch.fnmatchcase(f, glob + "/*")
                   for f in FILES):
                return True
        elif glob in FILE_SET or any(f.startswith(glob + "/") for f in FILES):
            return True
    return False


def missing_paths(doc: str, text: str) -> list[str]:
    """The repository paths and relative links of a doc that name nothing in the repository."""
    bad = []
    for n, token in _path_tokens(text):
        if not names_repository_file(token):
            bad.append(f"{doc}:{n}: {token}")
    base = PurePosixPath(doc).parent
    for m in re.finditer(r"\]\(([^)\s]+)\)", text):
        target = m.group(1).split("#", 1)[0]
        if not target or re.match(r"[a-z][a-z0-9+.-]*:", target):
            continue  # an anchor in the page, or a URL
        resolved = str(PurePosixPath(*(base / target).parts))
        parts: list[str] = []
        for p in resolved.split("/"):
            if p == "..":
                if parts:
                    parts.pop()
            elif p not in ("", "."):
                parts.append(p)
        if not names_repository_file("/".join(parts)):
            bad.append(f"{doc}:{text.count(chr(10), 0, m.start()) + 1}: link {m.group(1)}")
    return bad


def _blank(m: re.Match) -> str:
    """The match replaced by its line breaks only, so that line numbers stay."""
    return "\n" * m.group(0).count("\n")


def prose(text: str) -> str:
    """``text`` without its command lines: fenced code blocks, and inline code spans that start
    with ``./mf`` or ``mpiexec`` (a span may run over line breaks, as markdown allows)."""
    text = re.sub(r"^(```|~~~)[^\n]*\n.*?^\1[^\n]*$", _blank, text, flags=re.M | re.S)

    def span(m: re.Match) -> str:
        return _blank(m) if m.group(1).lstrip().startswith(("./mf", "mpiexec")) else m.group(0)

    return re.sub(r"`([^`]+)`", span, text)


def results_pointers(doc: str, text: str) -> list[str]:
    """The results/ paths a doc names outside a command line."""
    allowed = {p for f, p, _ in RESULTS_EXCEPTIONS if f == doc}
    body = prose(text)
    bad = []
    for m in re.finditer(r"(?<![\w./-])results/[\w.<>*{}-][^\s`'\"),;]*", body):
        path = m.group(0).rstrip(".:")
        if path not in allowed:
            bad.append(f"{doc}:{body.count(chr(10), 0, m.start()) + 1}: {path}")
    return bad


# -- the checks' own behaviour -------------------------------------------------------------------

def test_history_words_are_found_whole_and_excepted_by_line():
    found = history_words("x.md", "Made in session 12.\nThe sessions' runs.\nObsessional.\n"
                                  "A pytest fixture (scope=\"session\").\n"
                                  "It is used to find t_b.\nThe detector used to jump.\n"
                                  "Made with commit 3c5abb8 (before the fix).")
    assert [f.split(": ")[1] for f in found] == [
        "session", "session", "used to (once did)", "before/after the fix",
        "commit hash as a date"]
    assert found[0].startswith("x.md:1:") and found[2].startswith("x.md:6:")


def test_paths_links_and_results_pointers_are_found():
    doc = ("See docs/analysis.md, scripts/no_such_script.py and `tests/test_docs.py::test_x`; "
           "docs/benchmarks/timescales_tb_<name>.json, membrane_fem/*.py, "
           "[fig](figures/no_such.png), [up](../README.md) and https://x.org/docs/none.md.\n"
           "Evidence in results/old_run; `./mf run collapse --out results/new` and\n"
           "`./mf python scripts/fig_power.py results/a\n"
           "  --json docs/benchmarks/bench_budget.json`.\n"
           "```\n./mf python scripts/sweep.py collect results/sweep\n```\n"
           "`scripts/sweep.py run --out results/inline`.")
    missing = missing_paths("docs/x.md", doc)
    assert missing == ["docs/x.md:1: scripts/no_such_script.py",
                       "docs/x.md:1: link figures/no_such.png"]
    assert results_pointers("docs/x.md", doc) == ["docs/x.md:2: results/old_run",
                                                   "docs/x.md:8: results/inline"]


def test_the_lists_name_real_files():
    assert FILES, "git lists no files"
    assert all(f is None or f in FILE_SET for f, _, _ in EXCEPTIONS)
    assert all(f in FILE_SET for f, _, _ in RESULTS_EXCEPTIONS)
    assert all(reason for _, _, reason in EXCEPTIONS + RESULTS_EXCEPTIONS)


# -- the repository --------------------------------------------------------------------------------

@pytest.mark.parametrize("path", HISTORY_FILES)
def test_no_history_words(path):
    text = (ROOT / path).read_text(encoding="utf-8", errors="replace")
    found = history_words(path, text)
    assert not found, "history words (the chronology belongs in git log):\n" + "\n".join(found)


@pytest.mark.parametrize("doc", DOCS)
def test_doc_paths_name_repository_files(doc):
    bad = missing_paths(doc, (ROOT / doc).read_text(encoding="utf-8"))
    assert not bad, "paths or links that name no file of the repository:\n" + "\n".join(bad)


@pytest.mark.parametrize("doc", DOCS)
def test_doc_names_results_only_in_commands(doc):
    bad = results_pointers(doc, (ROOT / doc).read_text(encoding="utf-8"))
    assert not bad, ("results/ paths outside a command line (name the command that regenerates "
                     "the evidence, or the tracked JSON/figure):\n" + "\n".join(bad))
