"""One command authority with two publishers (issue 12, item 3), every party its own process over
real DDS: vsm_sim's rig (quasi-static model behind the simulated CANopen devices, python-can-remote
bridge on 127.0.0.1), the driver on that bridge, the controller (it claims the actuators), and a
second command source (support/command_source.py) that commands leg 1 INTRUDE away and a
load-unit leg force, claiming the actuators again and again. While the controller commands, the
second source is refused, its commands are rejected and counted (RigState, /diagnostics) and move
nothing; the controller killed, its claim lapses with the command watchdog and the second source
takes over and is obeyed; its release frees the actuators. (That its LoadCommands move nothing is
asserted on the simulated drives themselves in test_driver_node: RigState has no load-unit mode yet.)

Tolerance: HOLD 0.5 mm, the no-jump bound of the integration tests (the intruder's offset is 3 mm)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray

from support.driver_process import STARTUP_TIMEOUT, DriverProcess
from support.ros_process import python_module, start_process, stop_process
from vsm_bringup.system import controller_process
from vsm_control import topics
from vsm_interfaces.msg import RigState, StiffnessSetpoint
from vsm_interfaces.srv import CommandAuthority

pytestmark = pytest.mark.integration

CONTROLLER = "/vsm_controller"       # the controller's client id: its fully qualified node name
INTRUDER = "intruder"
INTRUDE = 3e-3                       # [m]
HOLD = 5e-4                          # [m]
REJECTIONS = 100                     # second-source commands rejected before judging (1 s at 50 Hz x 2 topics)


def _bus_values(diags: list) -> dict:
    status = next(s for s in diags[-1].status if s.name == "vsm_driver: bus")
    return {kv.key: kv.value for kv in status.values}


def test_two_publishers_only_the_authority_is_obeyed_and_a_dead_holder_lapses(probe, sim_rig_process, tmp_path):
    rig_states = probe.collect(RigState, topics.RIG_STATE)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    setpoints = probe.create_publisher(StiffnessSetpoint, topics.STIFFNESS_SETPOINT, topics.COMMAND_QOS)
    driver = DriverProcess(tmp_path / "driver.log", sim_rig_process.channel)
    controller = controller_process(tmp_path).start()
    intruder = None
    log = tmp_path / "intruder.log"
    try:
        assert probe.transition(1) and probe.transition(3)          # configure, activate

        def commanding() -> bool:       # the neutral pose until the controller holds and commands
            sp = StiffnessSetpoint(pitch_stiffness=math.nan, roll_stiffness=math.nan)
            sp.header.stamp = probe.get_clock().now().to_msg()
            setpoints.publish(sp)
            return bool(rig_states) and rig_states[-1].command_authority == CONTROLLER and rig_states[-1].enabled \
                and not rig_states[-1].holding
        probe.wait(commanding, STARTUP_TIMEOUT, "the controller holding and commanding the actuators")
        seen = len(rig_states)
        probe.wait(lambda: len(rig_states) >= seen + 50, STARTUP_TIMEOUT, "50 RigStates")
        q0 = np.array(rig_states[-1].actuator_positions)
        target = q0 + np.array([INTRUDE, 0.0, 0.0])
        rejected0 = rig_states[-1].commands_rejected_authority
        intruder = start_process(python_module(
            "support.command_source", "--client-id", INTRUDER,
            "--resources", str(CommandAuthority.Request.RESOURCE_ACTUATORS),
            "--lengths", *(f"{v:.9f}" for v in target), "--load-force", "80.0", "80.0"), log)
        worst = [0.0]

        def rejected() -> bool:
            worst[0] = max(worst[0], float(np.max(np.abs(np.array(rig_states[-1].actuator_positions) - q0))))
            return rig_states[-1].commands_rejected_authority - rejected0 >= REJECTIONS
        probe.wait(rejected, STARTUP_TIMEOUT, f"{REJECTIONS} of the second source's commands rejected")
        print(f"second source: {rig_states[-1].commands_rejected_authority - rejected0} commands rejected, "
              f"largest actuator deviation {worst[0] * 1e3:.4f} mm (bound {HOLD * 1e3:g} mm)")
        assert worst[0] < HOLD
        assert rig_states[-1].command_authority == CONTROLLER
        assert f"claim: success=False refused: actuators held by '{CONTROLLER}'" in log.read_text()
        probe.wait(lambda: diags and int(_bus_values(diags).get("commands_rejected_authority", 0)) > rejected0,
                   STARTUP_TIMEOUT, "the rejections in /diagnostics")
        assert _bus_values(diags)["command_authority_actuators"] == CONTROLLER

        # The controller dies: its claim lapses with the command watchdog; the second source takes over.
        controller.kill()
        probe.wait(lambda: rig_states[-1].command_authority == INTRUDER, STARTUP_TIMEOUT, "the second source's claim")
        probe.wait(lambda: abs(rig_states[-1].actuator_positions[0] - target[0]) < 1e-4, STARTUP_TIMEOUT,
                   "leg 1 at the second source's target")
        stop_process(intruder)                                           # SIGINT: it releases
        assert "released: success=True" in log.read_text(), log.read_text()
        probe.wait(lambda: rig_states[-1].command_authority == "", STARTUP_TIMEOUT, "the actuators free")
    finally:
        if intruder is not None:
            stop_process(intruder)
        controller.stop()
        assert driver.stop() == 0, driver.text()[-3000:]
