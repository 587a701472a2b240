"""The driver against vsm_sim's simulated rig (in-process on python-can's virtual bus, or as its own
process behind the remote bridge): these tests need vsm_sim, so they live here, not in vsm_control's
package tests (vsm_control must not depend on vsm_sim). `support` is tests/support."""
import sys
from pathlib import Path

import pytest

TESTS = str(Path(__file__).resolve().parents[1])
if TESTS not in sys.path:
    sys.path.insert(0, TESTS)


@pytest.fixture(scope="module")
def probe():
    """The test's ROS participant for the driver process tests (support.driver_process.DriverProbe)."""
    import rclpy

    from support.driver_process import DriverProbe

    rclpy.init()
    probe = DriverProbe("driver_test_probe")
    try:
        yield probe
    finally:
        probe.destroy_node()
        rclpy.shutdown()


@pytest.fixture(scope="module")
def sim_rig_process(tmp_path_factory):
    """vsm_sim's rig as its own process behind the bridge, shared by a module's driver processes."""
    from support.driver_process import RigProcess

    rig = RigProcess(tmp_path_factory.mktemp("sim_rig"))
    try:
        yield rig
    finally:
        rig.stop()
