"""The simulated rig's ROS side (`vsm_sim rig --ros`): a test backend's control panel.

Node `vsm_sim_rig`:
  srv vsm_sim/inject_fault (vsm_interfaces/InjectFault): faults injected into the frames and readings
      of the running SimRig through vsm_sim.faults.FaultInjector, every request validated first
      (vsm_sim.fault_requests; a refusal is success=False with the reason);
  srv vsm_sim/set_fixture (vsm_interfaces/SetFixture): the workshop fixtures of commissioning (vented
      springs, detached control unit, pinned ankle) on the rig model (SimRig.set_fixture; the dynamic
      model has them, the quasi-static one answers success=False).
  pub vsm_sim/true_state (vsm_interfaces/SimTruth): the model's true state for tests (vsm_sim.true_state).
The rig's CAN side is unaffected by this node; the driver sees the faults and fixtures only on the bus.
"""
from __future__ import annotations

import threading

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from vsm_interfaces.srv import InjectFault, SetFixture

from .fault_requests import FaultRequest, FaultRequestError, channel_full_scales, max_error_frames, validate_request
from .faults import FaultInjector
from .true_state import attach_true_state

DEFAULT_EMCY = 0x2310   # continuous overcurrent
INJECT_FAULT_SERVICE = "vsm_sim/inject_fault"
SET_FIXTURE_SERVICE = "vsm_sim/set_fixture"


class RigFaultService(Node):
    def __init__(self, injector: FaultInjector):
        super().__init__("vsm_sim_rig")
        self.injector = injector
        self.handles = {}
        rig = injector.rig
        self._limits = dict(channels=channel_full_scales(rig.module), drives=[d.name for d in rig.drives],
                            node_ids=[d.node_id for d in rig.devices], max_error_frames=max_error_frames())
        self.create_service(InjectFault, INJECT_FAULT_SERVICE, self._on_inject)
        self.create_service(SetFixture, SET_FIXTURE_SERVICE, self._on_set_fixture)
        self.truth = attach_true_state(self, rig)

    def _on_set_fixture(self, request, response):
        """Set the three fixture flags at once (each stays until set false); a model without fixtures
        or a failing change answers success=False with the reason."""
        try:
            state = self.injector.rig.set_fixture(request.vent_springs, request.detach_load_unit, request.pin_ankle)
            response.success = True
            response.message = "fixtures: " + ", ".join(f"{k} {'on' if v else 'off'}" for k, v in state.items())
            self.get_logger().warning(response.message)
        except Exception as exc:      # a request must not end the service (or the rig)
            response.success, response.message = False, f"refused: {type(exc).__name__}: {exc}"
            self.get_logger().error(f"SetFixture {response.message}")
        return response

    def _inject(self, req: FaultRequest):
        inj = self.injector
        kind = req.fault
        if kind == "stick_sensor":
            return inj.stick_sensor(req.target)
        if kind == "noisy_sensor":
            return inj.noisy_sensor(req.target, req.value)
        if kind == "drive_fault":
            return inj.drive_fault(req.target, req.value or DEFAULT_EMCY, persistent=req.persistent)
        if kind == "heartbeat_loss":
            return inj.heartbeat_loss(req.target)
        if kind == "silence_node":
            return inj.silence_node(req.target)
        if kind == "error_frames":
            inj.error_frames(req.value)
            return None
        if kind == "bus_off":
            return inj.bus_off()
        return inj.cable_pulled()

    def _on_inject(self, request, response):
        """Validate every field (vsm_sim.fault_requests), then inject; a bad request or a failing
        injection answers success=False with the reason, and never reaches the executor."""
        try:
            req = validate_request(request.fault, request.target, request.value, request.persistent,
                                   handles=self.handles, **self._limits)
            if req.fault == "clear":
                if req.target is not None:
                    self.injector.clear(self.handles.pop(req.target))
                else:
                    self.injector.clear()
                    self.handles.clear()
                response.success, response.message = True, "cleared"
                return response
            handle = self._inject(req)
            if handle is not None:
                self.handles[handle.id] = handle
                response.handle = handle.id
            response.success = True
            response.message = f"injected {request.fault} {request.target}".strip()
            self.get_logger().warning(response.message)
        except FaultRequestError as exc:
            response.success, response.message = False, f"refused: {exc}"
            self.get_logger().warning(f"InjectFault {response.message}")
        except Exception as exc:      # an injection that fails must not end the service (or the rig)
            response.success, response.message = False, f"failed: {type(exc).__name__}: {exc}"
            self.get_logger().error(f"InjectFault {response.message}")
        return response


def start_ros_side(rig) -> tuple[RigFaultService, threading.Thread]:
    """rclpy node for `rig` (a started SimRig), spinning in a daemon thread."""
    # The rig process keeps its own SIGINT/SIGTERM handling (clean power-off).
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = RigFaultService(FaultInjector(rig))
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin():
        try:
            executor.spin()
        except ExternalShutdownException:
            pass

    thread = threading.Thread(target=spin, name="vsm-sim-ros", daemon=True)
    thread.start()
    return node, thread


def stop_ros_side(node: RigFaultService) -> None:
    node.injector.close()
    node.destroy_node()
    rclpy.try_shutdown()
