"""Helpers for multi-process ROS tests: start a node process, wait on conditions, stop it."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[2]


def start_process(args: list[str], log_path: Path, env: dict | None = None) -> subprocess.Popen:
    """Start `args` in its own process group, stdout+stderr into `log_path`."""
    full_env = dict(os.environ)
    full_env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    full_env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT / "tests"), full_env.get("PYTHONPATH")]))
    full_env["PYTHONUNBUFFERED"] = "1"
    if env:
        full_env.update(env)
    log = open(log_path, "w")
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=full_env, start_new_session=True)


def python_module(module: str, *extra: str) -> list[str]:
    return [sys.executable, "-m", module, *extra]


def stop_process(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 10.0) -> int:
    """Signal the whole process group; escalate to SIGKILL after `timeout` s. Returns the exit code."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)
    return proc.returncode


def wait_for(condition: Callable[[], bool], timeout: float, spin: Callable[[], None] | None = None,
             what: str = "condition") -> None:
    """Poll `condition` (spinning ROS through `spin` between polls) until true or `timeout` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        if spin is not None:
            spin()
        else:
            time.sleep(0.01)
    raise TimeoutError(f"timed out after {timeout:.1f} s waiting for {what}")
