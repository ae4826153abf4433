"""Helpers shared by the benchmark drivers: timing, the membrane-fem executable, and a
Markdown section between two markers rewritten in place."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")


def best_of(fn: Callable[[], T], n: int = 3) -> tuple[T, float]:
    """(result of the last call, best wall time in seconds over ``n`` calls)."""
    best, out = math.inf, None
    for _ in range(n):
        tick = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - tick)
    return out, best  # type: ignore[return-value]


def executable(name: str = "membrane-fem") -> str:
    """An executable of this Python's environment (``membrane-fem``, ``mpiexec``)."""
    return str(Path(sys.executable).parent / name)


def replace_section(doc: Path, begin: str, end: str, body: str, *, missing: str | None = None,
                    append: str | None = None) -> None:
    """Replace the text between the markers ``begin`` and ``end`` of ``doc`` by ``body``.

    ``missing``: the text to start from when ``doc`` does not exist (else it must exist);
    ``append``: added when the text has no ``begin`` marker (else the markers must be there)."""
    text = doc.read_text() if missing is None or doc.exists() else missing
    if append is not None and begin not in text:
        text += append
    head, rest = text.split(begin)
    _, tail = rest.split(end)
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(f"{head}{begin}\n{body}\n{end}{tail}")
