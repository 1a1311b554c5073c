"""The house style holds everywhere: ruff's lint rules and its formatter (pyproject.toml)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RUFF = Path(sys.executable).with_name("ruff")


def _ruff(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(RUFF), *args], cwd=ROOT, capture_output=True, text=True)


def test_ruff_lint_passes():
    r = _ruff("check", "--no-cache", ".")
    assert r.returncode == 0, r.stdout[-4000:]


def test_ruff_format_is_applied():
    r = _ruff("format", "--check", "--no-cache", ".")
    assert r.returncode == 0, f"run `ruff format .`: {r.stdout[-4000:]}"
