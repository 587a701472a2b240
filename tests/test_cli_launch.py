"""A ROS 2 user's first hour, with the stock ros2 CLI: `ros2 launch` of the simulated rig, then the
verbs a user types (`ros2 lifecycle`, `ros2 topic pub --once`, `ros2 topic echo`, `ros2 param`,
`ros2 service call`), and Ctrl-C. Each test has its own ROS domain and stops its daemon.

Tolerances: pose 3 mrad (as tests/test_rig_integration.py: angle sensor noise and quantum, settling
of the dynamic rig against the quasi-static solve).
"""
from __future__ import annotations

import math

import pytest

from support.cli import CliDomain, domain_for, launched

pytestmark = pytest.mark.integration

POSE_TOL = 3e-3            # [rad]
START_TIMEOUT = 60.0       # [s] launch, DDS discovery, CANopen configure + enable
MOVE_TIMEOUT = 30.0        # [s]
# LoadCommand MODE_TORQUE, zero torque
FREE_ANKLE = "{header: {stamp: now, frame_id: cli}, mode: 1, torque: [0.0, 0.0]}"
CLAIM_LOAD_UNIT = "{client_id: cli, action: 0, resources: 2}"     # CommandAuthority: claim the load unit as 'cli'


def _setpoint(pitch: float, roll: float, header: str = "header: auto, ") -> str:
    return f"{{{header}pitch: {pitch}, roll: {roll}, pitch_stiffness: .nan, roll_stiffness: .nan}}"


@pytest.fixture
def cli(request, tmp_path):
    index = {"test_sim_launch_autostart_and_cli_verbs": 1, "test_lifecycle_by_hand_in_a_namespace": 2,
             "test_failing_node_ends_the_launch_without_orphans": 3}[request.node.originalname]
    domain = CliDomain(domain_for(index), tmp_path)
    yield domain
    domain.close()


def _pitch(cli: CliDomain, ns: str = "") -> float:
    return float(cli.field(f"{ns}/vsm/rig_state", "pitch"))


def test_sim_launch_autostart_and_cli_verbs(cli):
    with launched(cli, "vsm_bringup", "sim_rig.launch.py", "autostart:=true",
                  "use_robot_state_publisher:=false") as launch:
        launch.wait_output(r"vsm_driver active: drives enabled", START_TIMEOUT)
        # The daemon discovers the nodes within seconds, as a user sees it too.
        cli.ros2_until("lifecycle", "get", "/vsm_driver", expect="active", timeout=20.0)
        assert "vsm_control controller" in cli.ros2("pkg", "executables", "vsm_control").stdout
        # The documented way to let the ankle follow a setpoint: claim the control unit, free it, then set.
        assert "success=True" in cli.ros2("service", "call", "/vsm/command_authority",
                                          "vsm_interfaces/srv/CommandAuthority", CLAIM_LOAD_UNIT).stdout
        cli.ros2("topic", "pub", "--once", "-w", "1", "/vsm/load_command", "vsm_interfaces/msg/LoadCommand", FREE_ANKLE)
        cli.ros2("topic", "pub", "--once", "-w", "1", "/vsm/stiffness_setpoint", "vsm_interfaces/msg/StiffnessSetpoint",
                 _setpoint(0.1, 0.0))
        cli.wait(lambda: abs(_pitch(cli) - 0.1) < POSE_TOL, MOVE_TIMEOUT, "the ankle at pitch 0.1 rad")
        # Telemetry reaches a best-effort (sensor-data) subscriber, as RViz / PlotJuggler subscribe.
        assert math.isfinite(float(cli.field("/vsm/rig_state", "roll", "--qos-reliability", "best_effort")))
        assert "ankle_pitch" in cli.field("/joint_states", "name", "--qos-reliability", "best_effort")
        # An unstamped setpoint (no `header: auto`) is refused with a reason that says how to stamp it.
        cli.ros2("topic", "pub", "--once", "-w", "1", "/vsm/stiffness_setpoint", "vsm_interfaces/msg/StiffnessSetpoint",
                 _setpoint(0.0, 0.0, header=""))
        cli.wait(lambda: "header: auto" in cli.field("/vsm/controller_state", "last_rejection"), 20.0,
                 "the zero-stamp rejection in ControllerState")
        assert abs(_pitch(cli) - 0.1) < POSE_TOL                     # nothing moved
        # Parameters: descriptors with ranges; a value outside the range is refused.
        assert "Set parameter successful" in cli.ros2("param", "set", "/vsm_controller", "max_pose_rate", "0.2").stdout
        refused = cli.ros2("param", "set", "/vsm_controller", "max_pose_rate", "100.0", check=False).stdout
        assert "Set parameter successful" not in refused
        assert "0.2" in cli.ros2("param", "get", "/vsm_controller", "max_pose_rate").stdout
        assert "[rad/s]" in cli.ros2("param", "describe", "/vsm_controller", "max_pose_rate").stdout
        # The inverse solve as a service; an unknown objective code is refused, not solved.
        ok = cli.ros2("service", "call", "/vsm/solve_inverse", "vsm_interfaces/srv/SolveInverse",
                      "{pitch: 0.1, roll: 0.0, external_torque: [0.0, 0.0], pitch_stiffness: 900.0, "
                      "roll_stiffness: .nan, objective: 1}").stdout
        assert "success=True" in ok
        bad = cli.ros2("service", "call", "/vsm/solve_inverse", "vsm_interfaces/srv/SolveInverse",
                       "{pitch: 0.1, roll: 0.0, pitch_stiffness: .nan, roll_stiffness: .nan, objective: 255}").stdout
        assert "success=False" in bad and "unknown objective code 255" in bad
        # Ctrl-C: the launch ends and leaves no process behind.
        launch.descendants()
        assert len(launch.seen) >= 3
        launch.interrupt()
        assert launch.leftovers() == []


def test_lifecycle_by_hand_in_a_namespace(cli):
    with launched(cli, "vsm_bringup", "sim_rig.launch.py", "autostart:=false", "namespace:=rig1",
                  "use_robot_state_publisher:=false") as launch:
        launch.wait_output(r"vsm_sim rig ready", START_TIMEOUT)
        cli.ros2_until("lifecycle", "get", "/rig1/vsm_driver", expect="unconfigured", timeout=START_TIMEOUT)
        cli.ros2_until("lifecycle", "set", "/rig1/vsm_driver", "configure", expect="Transitioning successful")
        cli.ros2_until("lifecycle", "set", "/rig1/vsm_driver", "activate", expect="Transitioning successful")
        assert "active" in cli.ros2("lifecycle", "get", "/rig1/vsm_driver").stdout
        topics = cli.ros2("topic", "list").stdout.split()
        for name in ("/rig1/vsm/rig_state", "/rig1/vsm/controller_state", "/rig1/joint_states", "/diagnostics"):
            assert name in topics, f"{name} not in {topics}"
        assert "/vsm/rig_state" not in topics and "/joint_states" not in topics
        # The /**-keyed parameter file reached the namespaced nodes.
        assert "remote" in cli.ros2("param", "get", "/rig1/vsm_driver", "interface").stdout
        assert "0.9" in cli.ros2("param", "get", "/rig1/vsm_controller", "limit_margin").stdout
        assert "success=True" in cli.ros2("service", "call", "/rig1/vsm/command_authority",
                                          "vsm_interfaces/srv/CommandAuthority", CLAIM_LOAD_UNIT).stdout
        cli.ros2("topic", "pub", "--once", "-w", "1", "/rig1/vsm/load_command", "vsm_interfaces/msg/LoadCommand",
                 FREE_ANKLE)
        cli.ros2("topic", "pub", "--once", "-w", "1", "/rig1/vsm/stiffness_setpoint",
                 "vsm_interfaces/msg/StiffnessSetpoint", _setpoint(-0.05, 0.0))
        cli.wait(lambda: abs(_pitch(cli, "/rig1") + 0.05) < POSE_TOL, MOVE_TIMEOUT, "the ankle at pitch -0.05 rad")
        launch.interrupt()
        assert launch.leftovers() == []


def test_failing_node_ends_the_launch_without_orphans(cli, tmp_path):
    bad = tmp_path / "controller_bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    objective: no_such_objective\n")
    with launched(cli, "vsm_bringup", "sim_rig.launch.py", f"controller_params:={bad}",
                  "use_robot_state_publisher:=false") as launch:
        launch.wait_output(r"vsm_controller exited \(code [1-9]\d*\): stopping every process", START_TIMEOUT)
        launch.wait_exit(60.0)
        assert len(launch.seen) >= 2              # the rig and the driver had started
        assert launch.leftovers() == []
