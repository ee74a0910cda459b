"""The comparisons with OpenSim that call it in-process (``@pytest.mark.opensim``
in the other test modules), run in one fresh process that never imports
CasADi: the opensim and casadi wheels cannot share a process (see
conftest.py). Runs whenever the ``opensim`` package is installed (the
``bench`` extra; CI installs it)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).parent


def _marked_files() -> list[str]:
    return sorted(
        str(p)
        for p in TESTS.glob("test_*.py")
        if p.name != Path(__file__).name and "@pytest.mark.opensim" in p.read_text()
    )


@pytest.mark.skipif(importlib.util.find_spec("opensim") is None, reason="opensim not installed")
def test_opensim_comparisons_in_a_fresh_process() -> None:
    files = _marked_files()
    assert files, "no test is marked @pytest.mark.opensim"
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "opensim", *files],
        env={**os.environ, "MRSOLVE_OPENSIM_PROCESS": "1"},
        capture_output=True,
        text=True,
        timeout=900,
        cwd=TESTS.parent,
    )
    assert run.returncode == 0, run.stdout[-6000:] + run.stderr[-3000:]
    summary = run.stdout.strip().splitlines()[-1]
    assert " passed" in summary and "skipped" not in summary and "failed" not in summary, summary
