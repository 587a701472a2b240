"""The driver against vsm_sim's simulated rig (in-process on python-can's virtual bus, or as its own
process behind the remote bridge): these tests need vsm_sim, so they live here, not in vsm_control's
package tests (vsm_control must not depend on vsm_sim). `support` is tests/support (tests/conftest.py)."""
import pytest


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


@pytest.fixture(scope="module")
def truth():
    """vsm_sim's truth_moderate.yaml: a rig with moved attachment points, unequal filling pressures, dead
    volume, seal friction, load-cell and angle offsets, load-cell gains and power-up encoder offsets."""
    from vsm_control.config import config_path
    from vsm_sim.sim_config import SIM_PACKAGE
    from vsm_sim.truth import load_truth

    return load_truth(config_path("truth_moderate.yaml", SIM_PACKAGE))


@pytest.fixture(scope="module")
def calibrated(truth):
    """The driver's limits on a rig file that describes the truth (support.truth_calibration)."""
    from vsm_control.driver.safety import load_safety_limits

    from support.truth_calibration import calibrated_params

    return load_safety_limits(params=calibrated_params(truth))
