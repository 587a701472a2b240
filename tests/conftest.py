"""Workspace tests: `support` (tests/support) is importable from every test directory, whatever
order pytest collects them in (tests/calibration and tests/driver have no __init__.py, so pytest
puts only their own folder on sys.path)."""
import sys
from pathlib import Path

TESTS = str(Path(__file__).resolve().parent)
if TESTS not in sys.path:
    sys.path.insert(0, TESTS)
