"""Lint: the workspace's Python sources pass ruff with the rules of ruff.toml (pycodestyle E/W,
pyflakes F: undefined names, unused imports, redefinitions). A finding fails the test with ruff's
own report (file:line:column code message)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SOURCES = ["ros2_ws/src", "tests", "bench", "conftest.py"]


def test_sources_pass_ruff():
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise",
                           *SOURCES], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert "No module named ruff" not in proc.stderr, "ruff is not installed: ./setup installs requirements/lock.txt"
    assert proc.returncode == 0, f"ruff check found problems:\n{proc.stdout}{proc.stderr}"
