"""Start-up security check (vsm_control.security), ROS-free: when security is requested the RMW's
DDS-Security support is read from its libraries, and anything short of it is one clear refusal."""
from __future__ import annotations

import pytest

from vsm_control.security import FASTRTPS_NO_SECURITY, SecurityUnavailable, check_security


def _env(tmp_path, lib_bytes: bytes | None, **extra) -> dict:
    lib = tmp_path / "lib"
    lib.mkdir(exist_ok=True)
    if lib_bytes is not None:
        (lib / "librmw_fastrtps_shared_cpp.so").write_bytes(lib_bytes)
    return {"LD_LIBRARY_PATH": str(lib), **extra}


def test_nothing_requested_nothing_checked(tmp_path):
    assert check_security(["driver"], _env(tmp_path, None)) == ""


def test_security_on_a_fast_dds_without_it_is_refused(tmp_path):
    env = _env(tmp_path, b"\x7fELF..." + FASTRTPS_NO_SECURITY + b"...", ROS_SECURITY_ENABLE="true",
               ROS_SECURITY_KEYSTORE=str(tmp_path / "keys"))
    with pytest.raises(SecurityUnavailable, match="without DDS-Security.*refusing to start unsecured"):
        check_security(["driver", "--ros-args", "--enclave", "/vsm/driver"], env)


def test_security_on_a_fast_dds_with_it_passes(tmp_path):
    env = _env(tmp_path, b"\x7fELF... builtin.PKI-DH ...", ROS_SECURITY_ENABLE="true")
    assert "compiled in" in check_security(["driver"], env)


def test_an_enclave_without_security_enabled_is_refused(tmp_path):
    env = _env(tmp_path, b"\x7fELF", ROS_SECURITY_ENABLE="True")          # rcl wants exactly "true"
    with pytest.raises(SecurityUnavailable, match="enclave is requested \\(--enclave /vsm/driver\\)"):
        check_security(["driver", "--ros-args", "-p", "x:=1", "--enclave", "/vsm/driver"], env)


def test_an_unknown_rmw_cannot_be_confirmed(tmp_path):
    with pytest.raises(SecurityUnavailable, match="unknown RMW"):
        check_security(["x"], _env(tmp_path, None, ROS_SECURITY_ENABLE="true", RMW_IMPLEMENTATION="rmw_foo"))
