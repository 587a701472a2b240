"""The stock ros2 command line as a user types it, for the CLI integration tests.

Every command runs in a ROS domain of its test (`CliDomain`): its own daemon, stopped afterwards,
so tests never see each other's nodes. `Launch` runs `ros2 launch ...` in its own process group
and knows every process it started (psutil), to check that none is left behind.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

import psutil

CLI_TIMEOUT = 60.0          # [s] one ros2 verb (discovery included)


def domain_for(test_index: int) -> int:
    """A ROS domain for the test_index-th CLI test of this pytest run (1-3 the CLI tests, 4 the truth
    demo, 5 the calibration through ROS): 120-229, derived from the
    run's own ROS_DOMAIN_ID (conftest), so parallel runs and the run's other tests stay apart."""
    base = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    return 120 + (base % 11) * 10 + test_index % 10


class CliDomain:
    """Runs ros2 verbs in one ROS domain; `close()` stops that domain's ros2 daemon."""

    def __init__(self, domain: int, log_dir: Path):
        self.env = dict(os.environ)
        self.env["ROS_DOMAIN_ID"] = str(domain)
        self.env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.env["PYTHONUNBUFFERED"] = "1"
        self.log_dir = log_dir
        self.log_dir.mkdir(parents=True, exist_ok=True)

    def ros2(self, *args: str, timeout: float = CLI_TIMEOUT, check: bool = True) -> subprocess.CompletedProcess:
        """`ros2 <args>`; the output (stdout + stderr) is in `.stdout`. check: rc must be 0."""
        proc = subprocess.run(["ros2", *args], env=self.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, timeout=timeout)
        with open(self.log_dir / "cli.log", "a") as log:
            log.write(f"$ ros2 {' '.join(args)}\n{proc.stdout}\n[rc {proc.returncode}]\n")
        if check and proc.returncode != 0:
            raise AssertionError(f"ros2 {' '.join(args)} -> rc {proc.returncode}:\n{proc.stdout}")
        return proc

    def ros2_until(self, *args: str, expect: str, timeout: float = CLI_TIMEOUT) -> str:
        """`ros2 <args>` repeated until its output contains `expect` (the daemon discovers nodes
        within seconds, and a verb run before that answers "Node not found", as a user sees too)."""
        out = []
        self.wait(lambda: out.append(self.ros2(*args, check=False).stdout) or expect in out[-1], timeout,
                  f"`ros2 {' '.join(args)}` to print {expect!r} (last: {out[-1][-300:] if out else ''})")
        return out[-1]

    def field(self, topic: str, field: str, *extra: str, timeout: float = CLI_TIMEOUT) -> str:
        """One value of `topic` as `ros2 topic echo --once --field` prints it."""
        out = self.ros2("topic", "echo", "--once", "--field", field, *extra, topic, timeout=timeout).stdout
        # ros2 topic echo reports lost messages (QoS events) in the same stream, not always on a line
        # of its own: drop that notice, keep the value.
        out = re.sub(r"A message was lost!!!\s*total count change:\s*\d+\s*total count:\s*\d+", "", out)
        # the first value between the "---" separators (the notice can leave one in front)
        for chunk in re.split(r"^\s*---\s*$", out, flags=re.MULTILINE):
            if chunk.strip():
                return chunk.strip()
        return ""

    def wait(self, condition: Callable[[], bool], timeout: float, what: str, period: float = 0.5) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return
            time.sleep(period)
        raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")

    def close(self) -> None:
        subprocess.run(["ros2", "daemon", "stop"], env=self.env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=30)


class Launch:
    """`ros2 launch <package> <file> <args>` in its own process group, output to a log file."""

    def __init__(self, cli: CliDomain, package: str, file: str, *args: str):
        self.cli = cli
        self.log_path = cli.log_dir / f"launch_{file.replace('.', '_')}.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(["ros2", "launch", package, file, *args], env=cli.env, stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        self.seen: dict[int, psutil.Process] = {}

    def output(self) -> str:
        return self.log_path.read_text()

    def descendants(self) -> list[psutil.Process]:
        """The processes the launch runs now (remembered, so a test can check them after it ended)."""
        try:
            children = psutil.Process(self.proc.pid).children(recursive=True)
        except psutil.NoSuchProcess:
            children = []
        for child in children:
            self.seen.setdefault(child.pid, child)
        return children

    def wait_output(self, pattern: str, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.descendants()
            match = re.search(pattern, self.output())
            if match:
                return match
            if self.proc.poll() is not None:
                break
            time.sleep(0.2)
        raise TimeoutError(f"launch output never matched {pattern!r} (rc {self.proc.poll()}):\n{self.output()[-4000:]}")

    def interrupt(self, timeout: float = 30.0) -> int:
        """Ctrl-C, as in a terminal: SIGINT to the launch's process group."""
        self.descendants()
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
        return self.wait_exit(timeout)

    def wait_exit(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout)
        finally:
            self._log.flush()

    def leftovers(self, timeout: float = 10.0) -> list[str]:
        """Processes the launch started that are still running `timeout` s after it ended."""
        deadline = time.monotonic() + timeout
        alive = []
        while time.monotonic() < deadline:
            alive = [p for p in self.seen.values() if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
            if not alive:
                return []
            time.sleep(0.2)
        return [f"{p.pid} {' '.join(p.cmdline())[:120]}" for p in alive]

    def kill(self) -> None:
        """Clean-up after a failed test: nothing may survive it."""
        procs = list(self.seen.values())
        try:
            procs.append(psutil.Process(self.proc.pid))
        except psutil.NoSuchProcess:
            pass
        for p in procs:
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass
        self._log.close()


@contextmanager
def launched(cli: CliDomain, package: str, file: str, *args: str) -> Iterator[Launch]:
    """A `Launch` for the with-block; if the block fails, its output is printed and every process
    it started is killed (nothing survives a failed test)."""
    launch = Launch(cli, package, file, *args)
    try:
        yield launch
    except BaseException:
        print(launch.output()[-6000:])
        launch.kill()
        raise
