"""The claimant's side of the driver's command authority (driver.authority; srv
vsm_interfaces/CommandAuthority on vsm/command_authority), for every node that sends ActuatorCommand
or LoadCommand: the controller, the demo, the calibration tool, tests and benchmarks.

    client = AuthorityClient(node, "vsm_controller", CommandAuthority.Request.RESOURCE_ACTUATORS)
    client.claim_async()                 # non-blocking: answered while the node spins
    msg.header.frame_id = client.client_id   # every command names its source
    client.release_async()               # on shutdown

`holds(rig_state)` tells from RigState whether the driver sees this client as the holder (a driver
restart or a lapsed claim clears it: claim again before commanding).
"""
from __future__ import annotations

import math
import time

from vsm_control import topics
from vsm_interfaces.msg import RigState
from vsm_interfaces.srv import CommandAuthority

REQ = CommandAuthority.Request
ANSWER_TIMEOUT = 2.0    # [s] a claim unanswered this long is abandoned and sent again


class AuthorityClient:
    def __init__(self, node, client_id: str, resources: int = REQ.RESOURCE_ALL):
        self.node, self.client_id, self.resources = node, client_id, int(resources)
        self.client = node.create_client(CommandAuthority, topics.COMMAND_AUTHORITY)
        self.pending = None              # the future of a claim in flight
        self._sent_at = -math.inf        # [s] monotonic, when `pending` was sent
        self.last_answer: CommandAuthority.Response | None = None

    def _request(self, action: int) -> REQ:
        return REQ(client_id=self.client_id, action=action, resources=self.resources)

    def in_flight(self) -> bool:
        """A claim sent and not answered yet, for less than ANSWER_TIMEOUT (a request the service never
        answered, e.g. sent while its discovery was incomplete, must not block every later claim)."""
        return (self.pending is not None and not self.pending.done()
                and time.monotonic() - self._sent_at < ANSWER_TIMEOUT)

    def claim_async(self):
        """Send a claim unless one is in flight or the service is not there; returns the future or None."""
        if self.in_flight():
            return self.pending
        if self.pending is not None and not self.pending.done():
            self.client.remove_pending_request(self.pending)      # unanswered: abandoned, sent again
        if not self.client.service_is_ready():
            return None
        self._sent_at = time.monotonic()
        self.pending = self.client.call_async(self._request(REQ.ACTION_CLAIM))
        self.pending.add_done_callback(self._answered)
        return self.pending

    def _answered(self, future) -> None:
        answer = future.result()
        self.last_answer = answer
        if answer is not None and not answer.success:
            self.node.get_logger().warning(f"command authority refused: {answer.message}", throttle_duration_sec=10.0)

    def release_async(self):
        if not self.client.service_is_ready():
            return None
        return self.client.call_async(self._request(REQ.ACTION_RELEASE))

    def holds(self, rig_state: RigState | None) -> bool:
        """Whether `rig_state` shows this client holding every one of its resources."""
        if rig_state is None:
            return False
        ok = True
        if self.resources & REQ.RESOURCE_ACTUATORS:
            ok = ok and rig_state.command_authority == self.client_id
        if self.resources & REQ.RESOURCE_LOAD_UNIT:
            ok = ok and rig_state.load_unit_authority == self.client_id
        return ok


def claim(node, client_id: str, resources: int, spin, timeout: float) -> CommandAuthority.Response:
    """Claim and wait for the answer, spinning with `spin(seconds)`; a claim unanswered for
    ANSWER_TIMEOUT is sent again (the first may have gone to a server that is gone). Raises
    TimeoutError, or RuntimeError with the driver's reason when refused."""
    client = AuthorityClient(node, client_id, resources)
    deadline = time.monotonic() + timeout
    try:
        while not client.client.service_is_ready():
            if time.monotonic() > deadline:
                raise TimeoutError(f"service {topics.COMMAND_AUTHORITY} not available after {timeout:g} s")
            spin(0.02)
        future = client.claim_async()
        while future is None or not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"no answer from {topics.COMMAND_AUTHORITY} after {timeout:g} s")
            spin(0.02)
            if (future is None or not future.done()) and not client.in_flight():
                future = client.claim_async()
        answer = future.result()
    finally:
        node.destroy_client(client.client)
    if not answer.success:
        raise RuntimeError(f"command authority refused: {answer.message}")
    return answer
