"""Workspace tests: `support` (tests/support) is importable from every test directory, whatever
order pytest collects them in (tests/calibration and tests/driver have no __init__.py, so pytest
puts only their own folder on sys.path)."""
import sys
from pathlib import Path

import pytest

TESTS = str(Path(__file__).resolve().parent)
if TESTS not in sys.path:
    sys.path.insert(0, TESTS)


@pytest.fixture(autouse=True, scope="module")
def _rclpy_context_released():
    """A module that leaves rclpy initialised fails here, and the context is shut down, so the next
    module's rclpy.init() does not fail for it ("Context.init() must only be called once")."""
    yield
    import rclpy
    if rclpy.ok():
        rclpy.try_shutdown()
        pytest.fail("this test module left rclpy initialised (its fixture or test did not shut it down)")
