"""The driver node's commissioning services (created at configure with the node's other entities):

  srv vsm/home        std_srvs/Trigger        home every incremental drive again (driver.homing): the
                                              drives switched off, each homed in turn, then enabled
                                              again if they were RUNNING; refused in FAULT or TARE
  srv vsm/tare_state  std_srvs/SetBool        true: enter the tare state (drives quick-stopped and off,
                                              commands refused, spring-model cross-check suspended);
                                              false: leave it (only when the full check passes again),
                                              then the drives are enabled again
  srv vsm/tare        vsm_interfaces/Tare     in the tare state: mean and std of `samples` raw readings
                                              of each asked channel (driver.tare); moves nothing

A request is answered success=False with the reason whenever it cannot be carried out; a request
never ends the process. The callbacks block the node's executor for their duration (a tare of N
samples: N cycles; homing: seconds), as the recover service does.
"""
from __future__ import annotations

import math
import time

from std_srvs.srv import SetBool, Trigger

from vsm_control import topics
from vsm_control.canbus.errors import CanBusError
from vsm_interfaces.srv import Tare

from .states import DriverFault, DriverState
from .tare import TareRefused, requested_samples, tare_statistics

NAN5, NAN2 = [math.nan] * 5, [math.nan] * 2


class CommissioningServices:
    """The three services of one DriverNode; `entities()` for the node's bookkeeping."""

    def __init__(self, node):
        self.node = node
        self._services = [
            node.create_service(Trigger, topics.HOME, self._on_home),
            node.create_service(SetBool, topics.TARE_STATE, self._on_tare_state),
            node.create_service(Tare, topics.TARE, self._on_tare),
        ]

    def entities(self) -> list[tuple[str, object]]:
        return [("srv", s) for s in self._services]

    def _active_cycle(self):
        cycle = self.node.cycle
        if cycle is None or not cycle.running:
            raise DriverFault("driver not active")
        return cycle

    def _log(self, ok: bool, message: str) -> None:
        # one call site per severity: rclpy's logger refuses a severity change at one site
        if ok:
            self.node.get_logger().info(message)
        else:
            self.node.get_logger().error(message)

    def _on_home(self, request, response):
        try:
            cycle = self._active_cycle()
            if cycle.state == DriverState.FAULT:
                raise DriverFault(f"driver in FAULT ({cycle.fault_reason}): recover first")
            if cycle.state == DriverState.TARE:
                raise DriverFault("driver in its tare state: leave it first (vsm/tare_state false)")
            t0 = time.monotonic()
            results = self.node.session.rehome()
            response.success = True
            response.message = f"homed in {time.monotonic() - t0:.2f} s: " + "; ".join(r.describe() for r in results)
        except (DriverFault, CanBusError) as exc:
            response.success, response.message = False, f"homing failed: {exc}"
        self._log(response.success, response.message)
        return response

    def _on_tare_state(self, request, response):
        try:
            cycle = self._active_cycle()
            if request.data:
                cycle.enter_tare()
                response.message = ("tare state: drives off, commands refused, spring-model cross-check suspended; "
                                    "set the fixtures, then call vsm/tare")
            else:
                cycle.leave_tare()
                cycle.enable()
                response.message = "tare state left: full checks, drives enabled"
            response.success = True
        except DriverFault as exc:
            response.success, response.message = False, str(exc)
        self._log(response.success, response.message)
        return response

    def _on_tare(self, request, response):
        response.force_offsets, response.force_std = NAN5, NAN5
        response.angle_offsets, response.angle_std = NAN2, NAN2
        try:
            cycle = self._active_cycle()
            if not (request.forces or request.angles):
                raise TareRefused("nothing to tare: set forces and/or angles")
            n = requested_samples(int(request.samples), cycle.limits)
            result = tare_statistics(cycle.tare_samples(n), request.forces, request.angles, cycle.limits)
            response.force_offsets, response.force_std = list(result.force_offsets), list(result.force_std)
            response.angle_offsets, response.angle_std = list(result.angle_offsets), list(result.angle_std)
            response.samples = result.samples
            response.success, response.message = True, result.describe()
        except (DriverFault, TareRefused) as exc:
            response.success, response.message = False, f"tare refused: {exc}"
        self._log(response.success, response.message)
        return response
