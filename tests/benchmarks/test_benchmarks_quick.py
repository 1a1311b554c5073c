"""Every benchmark script runs in its quick mode and prints its figures, so none can rot
unseen: parametrised over benchmarks/*.py, so a new script without --quick fails here.

Each runs in its own process, as a user runs it (`python benchmarks/NAME.py --quick`);
it must exit 0 and print one JSON document on stdout holding at least one number (its
figures). Speed is never asserted: the figures are what the scripts are for."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = sorted((ROOT / "benchmarks").glob("*.py"))


def _numbers(doc) -> int:
    """How many numbers (not booleans) a JSON document holds."""
    if isinstance(doc, dict):
        return sum(_numbers(v) for v in doc.values())
    if isinstance(doc, list):
        return sum(_numbers(v) for v in doc)
    return int(isinstance(doc, (int, float)) and not isinstance(doc, bool))


def test_the_benchmarks_are_found():
    assert len(SCRIPTS) >= 10, SCRIPTS


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_quick_mode_runs_and_prints_figures(script, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HOME": str(tmp_path)}
    proc = subprocess.run(
        [sys.executable, str(script), "--quick"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, (
        f"{script.name} --quick exited {proc.returncode}:\n" + (proc.stderr[-2000:])
    )
    try:
        doc = json.loads(proc.stdout)
    except ValueError:
        pytest.fail(f"{script.name} --quick printed no JSON document:\n{proc.stdout[-1000:]}")
    assert isinstance(doc, dict) and _numbers(doc) > 0, proc.stdout[-1000:]
