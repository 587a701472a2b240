"""The driver's side of the command authority in ROS (policy: driver.authority): the service
vsm/command_authority (vsm_interfaces/srv/CommandAuthority) and the check of each command's source
(header.frame_id) in the command callbacks."""
from __future__ import annotations

import time

from vsm_control import topics
from vsm_interfaces.srv import CommandAuthority as CommandAuthoritySrv

from .authority import ACTUATORS, LOAD_UNIT, CommandAuthority

RESOURCE_BITS = ((CommandAuthoritySrv.Request.RESOURCE_ACTUATORS, ACTUATORS),
                 (CommandAuthoritySrv.Request.RESOURCE_LOAD_UNIT, LOAD_UNIT))


def resources_of(mask: int) -> tuple[str, ...] | None:
    """The resources of a RESOURCE_* mask, or None for an invalid mask."""
    if not 0 < mask <= CommandAuthoritySrv.Request.RESOURCE_ALL:
        return None
    return tuple(name for bit, name in RESOURCE_BITS if mask & bit)


class AuthorityService:
    """Serves vsm/command_authority for `node` over `authority` (monotonic clock)."""

    def __init__(self, node, authority: CommandAuthority):
        self.node, self.authority = node, authority

    def entities(self) -> list:
        return [("srv", self.node.create_service(CommandAuthoritySrv, topics.COMMAND_AUTHORITY, self._on_request))]

    def _on_request(self, request, response):
        now = time.monotonic()
        resources = resources_of(int(request.resources))
        if resources is None:
            ok, message = False, (f"unknown resources mask {request.resources} (CommandAuthority.RESOURCE_*: "
                                  f"1 actuators, 2 load unit, 3 both)")
        elif request.action == CommandAuthoritySrv.Request.ACTION_CLAIM:
            ok, message = self.authority.claim(request.client_id, resources, now)
        elif request.action == CommandAuthoritySrv.Request.ACTION_RELEASE:
            ok, message = self.authority.release(request.client_id, resources, now)
        else:
            ok, message = False, f"unknown action {request.action} (CommandAuthority.ACTION_*: 0 claim, 1 release)"
        response.success, response.message = ok, message
        response.actuators_holder = self.authority.holder(ACTUATORS, now)
        response.load_unit_holder = self.authority.holder(LOAD_UNIT, now)
        if ok:       # (rclpy's logger wants one severity per call site)
            self.node.get_logger().info(f"command authority: {message}")
        else:
            self.node.get_logger().warning(f"command authority: {message}")
        return response
