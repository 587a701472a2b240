"""One command authority with two publishers (issue 12, item 3), every party its own process over
real DDS: the simulated rig, the driver on its bridge at 4 ms, the controller (it claims the
actuators), and a second command source (support/command_source.py) that commands leg 1 INTRUDE
away from where the controller holds it and a load-unit leg force, claiming the actuators again
and again. While the controller commands, the second source is refused, its commands are rejected
and counted (RigState, /diagnostics) and nothing of them moves; when the controller is killed its
claim lapses with the command watchdog and the second source takes over (it is obeyed); its release
frees the actuators; a restarted controller claims them again and releases them on shutdown.

Tolerance: HOLD 0.5 mm, the no-jump bound of the integration tests (the spindles hold their
position within the drives' following error; the intruder's offset is 3 mm)."""
from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray

from support.rig_system import STARTUP_TIMEOUT, rig_system
from support.ros_process import python_module, start_process, stop_process
from vsm_control import topics
from vsm_interfaces.msg import RigState
from vsm_interfaces.srv import CommandAuthority

pytestmark = pytest.mark.integration

CONTROLLER = "/vsm_controller"       # the controller's client id: its fully qualified node name
INTRUDER = "intruder"
INTRUDE = 3e-3                       # [m] the second source's offset on leg 1
HOLD = 5e-4                          # [m]
REJECTIONS = 100                     # second-source commands seen rejected before judging (2 s at 50 Hz)
TIMEOUT = 30.0                       # [s] waits on a loaded host


def _positions(rig) -> np.ndarray:
    return np.array(rig.rig_state.actuator_positions, dtype=float)


def _bus_values(diags: list) -> dict:
    status = next(s for s in diags[-1].status if s.name == "vsm_driver: bus")
    return {kv.key: kv.value for kv in status.values}


def test_two_publishers_only_the_authority_is_obeyed(tmp_path):
    with rig_system(tmp_path) as rig:
        diags: list[DiagnosticArray] = []
        rig.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, diags.append, topics.MONITOR_QOS)
        rig.send_load_torque((0.0, 0.0))          # the test holds the load unit: torque mode, free ankle
        rig.send_setpoint_acknowledged(0.0, 0.0)
        rig.wait(lambda: rig.rig_state.command_authority == CONTROLLER, TIMEOUT, "the controller's claim")
        rig.wait_rig_states(50)
        q0 = _positions(rig)
        target = q0 + np.array([INTRUDE, 0.0, 0.0])
        rejected0 = rig.rig_state.commands_rejected_authority
        log = tmp_path / "intruder.log"
        intruder = start_process(python_module(
            "support.command_source", "--client-id", INTRUDER,
            "--resources", str(CommandAuthority.Request.RESOURCE_ACTUATORS),
            "--lengths", *(f"{v:.9f}" for v in target), "--load-force", "80.0", "80.0"), log)
        try:
            worst = [0.0]

            def watched() -> bool:
                worst[0] = max(worst[0], float(np.max(np.abs(_positions(rig) - q0))))
                assert rig.rig_state.load_unit_mode == RigState.LOAD_UNIT_TORQUE
                return rig.rig_state.commands_rejected_authority - rejected0 >= REJECTIONS

            rig.wait(watched, TIMEOUT, f"{REJECTIONS} of the second source's commands rejected")
            text = log.read_text()
            assert f"claim: success=False refused: actuators held by '{CONTROLLER}'" in text, text
            assert rig.rig_state.command_authority == CONTROLLER
            print(f"second source: {rig.rig_state.commands_rejected_authority - rejected0} commands rejected, "
                  f"largest actuator deviation {worst[0] * 1e3:.3f} mm (bound {HOLD * 1e3} mm)")
            assert worst[0] < HOLD
            rig.wait(lambda: diags and int(_bus_values(diags).get("commands_rejected_authority", 0)) > rejected0,
                     TIMEOUT, "the rejections in /diagnostics")
            assert _bus_values(diags)["command_authority_actuators"] == CONTROLLER

            # The controller dies: its claim lapses with the command watchdog, the second source takes over.
            rig.controller.kill()
            rig.wait(lambda: rig.rig_state.command_authority == INTRUDER, TIMEOUT, "the second source's claim")
            rig.wait(lambda: abs(_positions(rig)[0] - target[0]) < HOLD / 5, TIMEOUT, "leg 1 at the second source's target")
            assert rig.rig_state.load_unit_mode == RigState.LOAD_UNIT_TORQUE       # it never held the load unit
        finally:
            stop_process(intruder)
        assert "released: success=True" in log.read_text(), log.read_text()
        rig.wait(lambda: rig.rig_state.command_authority == "", TIMEOUT, "the actuators free after the release")

        # A restarted controller claims again, commands, and releases on shutdown.
        rig.start_controller()
        rig.send_setpoint_acknowledged(0.0, 0.0)
        rig.wait(lambda: rig.rig_state.command_authority == CONTROLLER, TIMEOUT, "the restarted controller's claim")
        rig.wait(lambda: abs(_positions(rig)[0] - q0[0]) < HOLD, TIMEOUT, "leg 1 back at the controller's command")
        rig.controller.stop()
        rig.wait(lambda: f"'{CONTROLLER}' released actuators" in rig.driver.log_path.read_text(), STARTUP_TIMEOUT,
                 "the controller's release in the driver's log")
        rig.wait(lambda: rig.rig_state.command_authority == "", TIMEOUT, "the actuators free after the shutdown")
