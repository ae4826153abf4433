"""The ``mf`` launcher's environment set-up: one set-up at a time, stale locks taken over.

The venv here is a stand-in whose ``bin/python`` only logs the pip calls made through it (with
the launcher's pid) and sleeps, so the tests run in seconds and touch no real environment.
"""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

MF = Path(__file__).resolve().parents[1] / "mf"

FAKE_PYTHON = """#!/usr/bin/env bash
echo "start $PPID $*" >> "{log}"
sleep 1
echo "end $PPID" >> "{log}"
"""


def fake_venv(tmp_path: Path) -> tuple[Path, Path]:
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    log = tmp_path / "pip.log"
    python = venv / "bin" / "python"
    python.write_text(FAKE_PYTHON.format(log=log))
    python.chmod(0o755)
    return venv, log


def setup(venv: Path, **env: str) -> subprocess.Popen:
    e = dict(os.environ, MF_VENV=str(venv), MF_PYTHON=sys.executable, **env)
    return subprocess.Popen(["bash", str(MF), "setup"], env=e, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_two_setups_started_together_install_once_and_in_turn(tmp_path: Path) -> None:
    venv, log = fake_venv(tmp_path)
    jobs = [setup(venv), setup(venv)]
    outs = [j.communicate(timeout=120) for j in jobs]
    assert [j.returncode for j in jobs] == [0, 0], outs
    lines = log.read_text().splitlines()
    # one launcher ran both pip calls (upgrade pip, install the project), one after the other
    assert len(lines) == 4, lines
    assert [ln.split()[0] for ln in lines] == ["start", "end", "start", "end"]
    assert len({ln.split()[1] for ln in lines}) == 1
    assert "-m pip install -q --upgrade pip" in lines[0]
    assert (venv / ".mf-stamp").is_file()
    assert not Path(f"{venv}.mf-lock").exists()
    assert any("waiting for another set-up" in err for _, err in outs)
    # an up-to-date venv is not touched again
    again = setup(venv)
    again.communicate(timeout=60)
    assert again.returncode == 0 and len(log.read_text().splitlines()) == 4


def test_a_lock_left_by_a_dead_setup_is_taken_over(tmp_path: Path) -> None:
    venv, log = fake_venv(tmp_path)
    dead = subprocess.Popen(["true"])
    dead.wait()
    lock = Path(f"{venv}.mf-lock")
    lock.mkdir()
    (lock / "owner").write_text(f"{os.uname().nodename} {dead.pid}\n")
    job = setup(venv)
    _, err = job.communicate(timeout=60)
    assert job.returncode == 0, err
    assert "removing stale set-up lock" in err
    assert len(log.read_text().splitlines()) == 4
    assert not lock.exists()


@pytest.mark.parametrize("owner", ["live", "other host"])
def test_a_lock_held_by_a_live_or_remote_setup_is_waited_for(tmp_path: Path, owner: str) -> None:
    venv, log = fake_venv(tmp_path)
    lock = Path(f"{venv}.mf-lock")
    lock.mkdir()
    host = os.uname().nodename if owner == "live" else "elsewhere.example"
    (lock / "owner").write_text(f"{host} {os.getpid()}\n")
    t0 = time.monotonic()
    job = setup(venv, MF_LOCK_WAIT="2")
    _, err = job.communicate(timeout=60)
    assert job.returncode == 1
    assert "gave up waiting" in err and time.monotonic() - t0 >= 2
    assert not log.exists()  # nothing was installed past the lock
    assert lock.exists()  # and the other set-up's lock is left alone
