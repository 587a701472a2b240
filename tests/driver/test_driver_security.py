"""Security requested, security or nothing (README "Security on the rig network"): the driver
started with ROS_SECURITY_ENABLE=true and an SROS2 enclave on this workspace's RMW (the PyPI Fast
DDS build, DDS-Security compiled out) exits non-zero with one clear line instead of running
unsecured; an enclave without ROS_SECURITY_ENABLE=true is refused the same way. Whether the RMW
has DDS-Security is what vsm_control.security reads from its library; the test asserts the
driver's behaviour for the RMW installed here, and that the verdict matches that library."""
from __future__ import annotations

import pytest

from support.driver_process import STARTUP_TIMEOUT
from support.ros_process import python_module, start_process, stop_process
from vsm_control.security import rmw_security_support

pytestmark = pytest.mark.integration

ENCLAVE = "/vsm/driver"


def _keystore(tmp_path):
    """An SROS2 keystore layout (enclaves/<name>); its keys are never reached: the check runs first."""
    (tmp_path / "keystore" / "enclaves" / "vsm" / "driver").mkdir(parents=True)
    return str(tmp_path / "keystore")


def _run_driver(tmp_path, env: dict, *ros_args: str) -> tuple[int, str]:
    log = tmp_path / "driver.log"
    proc = start_process(python_module("vsm_control.driver.node", "--ros-args", "-p", "autostart:=false",
                                       *ros_args), log, env=env)
    try:
        rc = proc.wait(STARTUP_TIMEOUT)
    finally:
        stop_process(proc)
    return rc, log.read_text()


def test_security_requested_on_an_rmw_without_it_exits_with_one_line(tmp_path):
    supported, why = rmw_security_support("rmw_fastrtps_cpp")
    assert not supported, f"this workspace's RMW has DDS-Security ({why}): the refusal cannot be shown here"
    rc, text = _run_driver(tmp_path, {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Permissive",
                                      "ROS_SECURITY_KEYSTORE": _keystore(tmp_path)}, "--enclave", ENCLAVE)
    lines = [line for line in text.splitlines() if line.strip()]
    assert rc == 1, text
    assert len(lines) == 1, text
    assert lines[0].startswith("[ERROR] security: ROS_SECURITY_ENABLE=true but rmw_fastrtps_cpp"), text
    assert "without DDS-Security" in lines[0] and "refusing to start unsecured" in lines[0]


def test_an_enclave_without_security_enabled_is_refused(tmp_path):
    rc, text = _run_driver(tmp_path, {"ROS_SECURITY_ENABLE": "false", "ROS_SECURITY_KEYSTORE": ""},
                           "--enclave", ENCLAVE)
    assert rc == 1, text
    assert f"an enclave is requested (--enclave {ENCLAVE}) but ROS_SECURITY_ENABLE is 'false'" in text, text
