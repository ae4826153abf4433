"""The code passes the project's ruff configuration (pyproject.toml: line length 100, E/F/W/I/B).

The import order of the FEniCSx stack is part of it: modules import ``membrane_fem._backend``
before ``dolfinx`` and mark the boundary with ``# isort: split`` (membrane_fem/_backend.py).
"""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    pytest.importorskip("ruff")
    result = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "."],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
