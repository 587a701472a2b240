"""The gait demo on a truth rig it has no calibration for (vsm_sim truth_moderate.yaml with the ideal
config/rig.yaml): the driver's spring-model cross-check finds the model wrong while it homes the
drives at activation, and the demo ends with one line giving that reason and exit status 1 (a process
test: `gait_demo` as `./vsm demo --truth ...` runs it), in a ROS domain of its own (support.cli.domain_for,
as the CLI tests): no other test's driver, alive or just stopped, answers its lifecycle requests."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from support.cli import domain_for
from vsm_bringup.system import executable
from vsm_control.config import config_path
from vsm_sim.sim_config import SIM_PACKAGE

pytestmark = pytest.mark.integration

TRUTH = config_path("truth_moderate.yaml", SIM_PACKAGE)
DEMO_TIMEOUT = 240.0       # [s] the demo's processes start, configure, home, then fault
DOMAIN_INDEX = 4           # support.cli.domain_for: the CLI tests use 1..3


def test_the_uncalibrated_truth_rigs_demo_ends_with_one_line_and_exit_1(tmp_path):
    proc = subprocess.run([executable("vsm_bringup", "gait_demo"), "--truth", str(TRUTH), "--out", str(tmp_path),
                           "--stance-duration", "2", "--settle", "0.5"],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=DEMO_TIMEOUT,
                          env={**os.environ, "ROS_DOMAIN_ID": str(domain_for(DOMAIN_INDEX))})
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    print("\n".join(lines[-5:]), file=sys.stderr)
    assert proc.returncode == 1
    failed = [line for line in lines if line.startswith("[demo] failed:")]
    assert len(failed) == 1 and failed[0] == lines[-1]
    assert "sensors implausible: measured force" in failed[0] and "spring model" in failed[0]
    assert "Traceback" not in proc.stderr + proc.stdout
