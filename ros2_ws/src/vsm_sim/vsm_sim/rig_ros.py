"""The simulated rig's ROS side (`vsm_sim rig --ros`): a test backend's control panel.

Node `vsm_sim_rig`, service `vsm_sim/inject_fault` (vsm_interfaces/InjectFault): faults injected
into the frames and readings of the running SimRig through vsm_sim.faults.FaultInjector. The
rig's CAN side is unaffected by this node; the driver sees the faults only on the bus.
"""
from __future__ import annotations

import threading

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from vsm_interfaces.srv import InjectFault

from .faults import FaultInjector

DEFAULT_EMCY = 0x2310   # continuous overcurrent


class RigFaultService(Node):
    def __init__(self, injector: FaultInjector):
        super().__init__("vsm_sim_rig")
        self.injector = injector
        self.handles = {}
        self.create_service(InjectFault, "vsm_sim/inject_fault", self._on_inject)

    def _inject(self, fault: str, target: str, value: float, persistent: bool):
        inj = self.injector
        if fault in ("stick_sensor", "noisy_sensor"):
            names = sorted(ch.name for ch in inj.rig.module.channels.values())
            if target not in names:
                raise ValueError(f"unknown sensor channel {target!r} (one of {names})")
        if fault == "stick_sensor":
            return inj.stick_sensor(target)
        if fault == "noisy_sensor":
            return inj.noisy_sensor(target, float(value))
        if fault == "drive_fault":
            return inj.drive_fault(target, int(value) or DEFAULT_EMCY, persistent=persistent)
        if fault == "heartbeat_loss":
            return inj.heartbeat_loss(int(target))
        if fault == "silence_node":
            return inj.silence_node(int(target))
        if fault == "error_frames":
            inj.error_frames(int(value))
            return None
        if fault == "bus_off":
            return inj.bus_off()
        if fault == "cable_pulled":
            return inj.cable_pulled()
        raise ValueError(f"unknown fault {fault!r}")

    def _on_inject(self, request, response):
        try:
            if request.fault == "clear":
                if request.target:
                    self.injector.clear(self.handles.pop(int(request.target)))
                else:
                    self.injector.clear()
                    self.handles.clear()
                response.success, response.message = True, "cleared"
                return response
            handle = self._inject(request.fault, request.target, request.value, request.persistent)
            if handle is not None:
                self.handles[handle.id] = handle
                response.handle = handle.id
            response.success = True
            response.message = f"injected {request.fault} {request.target}".strip()
            self.get_logger().warning(response.message)
        except (KeyError, ValueError, LookupError) as exc:
            response.success, response.message = False, f"{type(exc).__name__}: {exc}"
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
