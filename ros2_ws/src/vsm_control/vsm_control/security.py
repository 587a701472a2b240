"""Start-up check of DDS-Security (SROS2): a node asked to run secured either can, or refuses to
start with one clear line, instead of running unsecured (README "Security on the rig network").

rcl runs a node unsecured without a word in two cases this module catches:
  * an enclave is requested (`--ros-args --enclave /vsm/driver`, ROS_SECURITY_ENCLAVE_OVERRIDE or
    ROS_SECURITY_KEYSTORE set) but ROS_SECURITY_ENABLE is not `true`: rcl ignores the enclave;
  * ROS_SECURITY_ENABLE=true with the default Permissive strategy, but the RMW's DDS has no
    DDS-Security: the PyPI Fast DDS build (the wheel setup's) is compiled with -DSECURITY=OFF, and
    rmw_fastrtps then drops the enclave's keys unless ROS_SECURITY_STRATEGY=Enforce.
Whether the RMW has DDS-Security is read from its shared libraries (no ROS needed): rmw_fastrtps
built without it carries the text "doesn't have the security libraries" (its #else branch), one
built with it carries Fast DDS's builtin plugin names instead; Cyclone DDS with security ships
its dds_security plugins. An RMW this module does not know is refused too (it cannot confirm it).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

DEFAULT_RMW = "rmw_fastrtps_cpp"
#: rmw_fastrtps_shared_cpp's error text, compiled in only when Fast DDS lacks DDS-Security.
FASTRTPS_NO_SECURITY = b"doesn't have the security libraries"


class SecurityUnavailable(RuntimeError):
    """Security is requested but cannot be provided; the message is the one line to print."""


def _enclave_requested(argv: list[str], env) -> str:
    """What asks for an enclave ('' = nothing)."""
    args = argv[argv.index("--ros-args") + 1:] if "--ros-args" in argv else []
    for i, a in enumerate(args):
        if a in ("--enclave", "-e") and i + 1 < len(args):
            return f"--enclave {args[i + 1]}"
        if a.startswith("--enclave="):
            return a
    for var in ("ROS_SECURITY_ENCLAVE_OVERRIDE", "ROS_SECURITY_KEYSTORE"):
        if env.get(var):
            return f"{var}={env[var]}"
    return ""


def _library_dirs(env) -> list[Path]:
    dirs = [Path(p) for p in env.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p]
    dirs += [Path(p) / "lib" for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs += [Path(sys.prefix) / "lib", Path("/opt/ros/jazzy/lib")]
    return [d for i, d in enumerate(dirs) if d not in dirs[:i]]


def _find(names: tuple[str, ...], env) -> Path | None:
    for d in _library_dirs(env):
        for name in names:
            if (d / name).is_file():
                return d / name
    return None


def rmw_security_support(rmw: str, env=os.environ) -> tuple[bool, str]:
    """(supported, why) for the RMW implementation `rmw`."""
    if rmw.startswith("rmw_fastrtps"):
        lib = _find(("librmw_fastrtps_shared_cpp.so",), env)
        if lib is None:
            return False, f"{rmw}: librmw_fastrtps_shared_cpp.so not found, DDS-Security cannot be confirmed"
        if FASTRTPS_NO_SECURITY in lib.read_bytes():
            return False, (f"{rmw} ({lib}) is built on a Fast DDS without DDS-Security (the PyPI build: "
                           "-DSECURITY=OFF); use an apt install of ROS 2 Jazzy (/opt/ros/jazzy)")
        return True, f"{rmw}: DDS-Security compiled in ({lib})"
    if rmw == "rmw_cyclonedds_cpp":
        lib = _find(("libdds_security_auth.so",), env)
        return (lib is not None), (f"{rmw}: DDS-Security plugins at {lib}" if lib else
                                   f"{rmw}: Cyclone DDS's security plugins (libdds_security_auth.so) not found")
    return False, f"{rmw}: unknown RMW, its DDS-Security support cannot be confirmed"


def check_security(argv: list[str] | None = None, env=os.environ) -> str:
    """Before rclpy.init: '' when security is not requested, the RMW's statement when it is and can
    be provided; raises SecurityUnavailable (one line) otherwise."""
    argv = sys.argv if argv is None else argv
    enabled = env.get("ROS_SECURITY_ENABLE", "") == "true"       # rcl's own test: exactly "true"
    requested = _enclave_requested(argv, env)
    if not enabled and not requested:
        return ""
    if not enabled:
        raise SecurityUnavailable(f"security: an enclave is requested ({requested}) but ROS_SECURITY_ENABLE is "
                                  f"{env.get('ROS_SECURITY_ENABLE', 'unset')!r}, not 'true': rcl would run "
                                  "unsecured; refusing to start")
    rmw = env.get("RMW_IMPLEMENTATION") or DEFAULT_RMW
    ok, why = rmw_security_support(rmw, env)
    if not ok:
        raise SecurityUnavailable(f"security: ROS_SECURITY_ENABLE=true but {why}; refusing to start unsecured")
    return why


def exit_unless_secure(argv: list[str] | None = None) -> None:
    """check_security for a node's main(): on SecurityUnavailable print its line and exit 1."""
    try:
        check_security(argv)
    except SecurityUnavailable as exc:
        print(f"[ERROR] {exc}", file=sys.stderr, flush=True)
        sys.exit(1)
