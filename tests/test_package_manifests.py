"""The packages' shape, checked on the sources: dependencies run one way and every runtime import is
declared in package.xml by its rosdep key.

  vsm_interfaces  <-  vsm_control (model, canbus, driver, controller)  <-  vsm_sim  <-  vsm_bringup
A module may import only packages to its left (tests of a package may also use what its own
package.xml lists as test_depend); vsm_control never imports vsm_sim or vsm_bringup, vsm_sim never
imports vsm_bringup. The ROS-free layers (vsm_control.model, .canbus, .config, .stamps,
.calibration) import no rclpy at all.
"""
from __future__ import annotations

import ast
import gc
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "ros2_ws" / "src"
ORDER = ["vsm_interfaces", "vsm_control", "vsm_sim", "vsm_bringup"]
ROS_FREE = ["vsm_control/model", "vsm_control/canbus", "vsm_control/config.py", "vsm_control/stamps.py",
            "vsm_control/calibration"]
# top-level import -> the rosdep key that provides it (ros/rosdistro jazzy + rosdep/python.yaml)
ROSDEP_KEY = {
    "rclpy": "rclpy", "lifecycle_msgs": "lifecycle_msgs", "std_msgs": "std_msgs", "std_srvs": "std_srvs",
    "sensor_msgs": "sensor_msgs", "diagnostic_msgs": "diagnostic_msgs", "rcl_interfaces": "rclpy",
    "builtin_interfaces": "rclpy", "ament_index_python": "ament_index_python", "launch": "launch",
    "launch_ros": "launch_ros", "numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib", "can": "python3-can", "canopen": "canopen-pip", "tqdm": "python3-tqdm",
    "mcap": "mcap-ros2-support", "mcap_ros2": "mcap-ros2-support",
    "vsm_interfaces": "vsm_interfaces", "vsm_control": "vsm_control", "vsm_sim": "vsm_sim",
    "vsm_bringup": "vsm_bringup",
}
# pip-only imports without a rosdep key: said so in the package.xml that needs them (a comment)
NO_ROSDEP_KEY = {"can_remote": "python-can-remote"}


def _imports(path: Path) -> set[str]:
    # GC off while parsing: a finalizer that runs inside the AST conversion (an earlier test's
    # python-can-remote bus, collected here) breaks CPython 3.11.7's recursion bookkeeping
    # ("SystemError: AST constructor recursion depth mismatch", python/cpython#106905).
    gc.disable()
    try:
        tree = ast.parse(path.read_text(), filename=str(path))
    finally:
        gc.enable()
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


def _package_modules(package: str) -> list[Path]:
    root = SRC / package / package
    return sorted(p for p in root.rglob("*.py")) if root.is_dir() else []


def _declared(package: str) -> tuple[set[str], str]:
    xml = (SRC / package / "package.xml").read_text()
    tree = ET.fromstring(xml)
    keys = {e.text.strip() for tag in ("depend", "exec_depend", "build_depend") for e in tree.iter(tag)}
    return keys, xml


@pytest.mark.parametrize("package", ["vsm_control", "vsm_sim", "vsm_bringup"])
def test_dependencies_run_one_way(package):
    forbidden = set(ORDER[ORDER.index(package) + 1:])
    offenders = [f"{p.relative_to(SRC)} imports {sorted(_imports(p) & forbidden)}"
                 for p in _package_modules(package) if _imports(p) & forbidden]
    assert offenders == []


def test_ros_free_layers_import_no_rclpy():
    offenders = []
    for rel in ROS_FREE:
        path = SRC / "vsm_control" / rel
        files = sorted(path.rglob("*.py")) if path.is_dir() else ([path] if path.exists() else [])
        offenders += [str(p.relative_to(SRC)) for p in files if _imports(p) & {"rclpy", "launch", "launch_ros"}]
    assert offenders == []


@pytest.mark.parametrize("package", ["vsm_control", "vsm_sim", "vsm_bringup"])
def test_every_runtime_import_is_declared_by_its_rosdep_key(package):
    declared, xml = _declared(package)
    stdlib = set(sys.stdlib_module_names)
    missing, unknown = [], []
    for path in _package_modules(package):
        for name in _imports(path) - stdlib - {package}:
            if name in NO_ROSDEP_KEY:
                if NO_ROSDEP_KEY[name] not in xml:
                    missing.append(f"{path.relative_to(SRC)}: {name} (pip {NO_ROSDEP_KEY[name]}: say it in a comment)")
            elif name not in ROSDEP_KEY:
                unknown.append(f"{path.relative_to(SRC)}: {name}")
            elif ROSDEP_KEY[name] not in declared:
                missing.append(f"{path.relative_to(SRC)}: {name} -> {ROSDEP_KEY[name]}")
    assert unknown == [], "imports without a known rosdep key (add them to ROSDEP_KEY after checking rosdistro)"
    assert missing == []


def test_manifests_use_rosdep_keys_only():
    """Keys that do not exist in Jazzy (seen in earlier manifests) stay out."""
    for package in ORDER:
        declared, _ = _declared(package)
        assert not declared & {"rclpy_lifecycle", "python3-canopen", "python-can-remote"}, package
