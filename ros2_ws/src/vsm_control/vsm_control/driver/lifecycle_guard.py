"""A lifecycle node that no ChangeState request can end (rclpy 7.1.6, ros2/rclpy#1209).

rclpy's LifecycleNode serves `<node>/change_state` with a callback that triggers the requested
transition in rcl's state machine. A transition that does not exist in the current state (an
unknown id, `activate` while active, `cleanup` while active, ...) makes rcl return an error,
which rclpy raises as RCLError inside the service callback, out of the executor's spin, and the
process ends. Upstream fixed it in the trigger itself (ros2/rclpy#1319: catch the error, log it,
answer failure); the wheels here predate that, so this module does it from outside:

  * the change_state service's callback is wrapped: a request whose transition (by label, else
    by id, as rclpy resolves it) is not among the current state's available transitions is
    answered success=False with a logged reason and never reaches rcl; an RCLError from a
    transition that was available (a race with another caller) is answered the same way;
  * `trigger(node, transition_id)` is the same check for the node's own transitions (autostart,
    shutdown on a signal), returning (success, reason) instead of raising.
"""
from __future__ import annotations

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy._rclpy_pybind11 import RCLError
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

#: Transition ids of lifecycle_msgs/Transition by name (for log lines).
TRANSITION_NAMES = {getattr(Transition, n): n[len("TRANSITION_"):].lower()
                    for n in dir(Transition) if n.startswith("TRANSITION_") and n.isupper()}


def available_transitions(node: LifecycleNode) -> dict[int, str]:
    """id -> label of the transitions available in the node's current state."""
    return {t[0]: t[1] for t in node._state_machine.available_transitions}


def _state_label(node: LifecycleNode) -> str:
    return node._state_machine.current_state[1]


def _unavailable(node: LifecycleNode, what: str, available: dict[int, str]) -> str:
    offered = ", ".join(f"{label} ({tid})" for tid, label in sorted(available.items())) or "none"
    return f"transition {what} is not available in state '{_state_label(node)}' (available: {offered})"


def resolve(node: LifecycleNode, transition_id: int, label: str = "") -> tuple[int | None, str]:
    """(transition id, "") if the transition (by `label` when given, else by id) is available in the
    node's current state, else (None, the reason)."""
    available = available_transitions(node)
    if label:
        for tid, name in available.items():
            if name == label:
                return tid, ""
        return None, _unavailable(node, f"'{label}'", available)
    if transition_id in available:
        return transition_id, ""
    name = TRANSITION_NAMES.get(transition_id, "unknown")
    return None, _unavailable(node, f"{transition_id} ({name})", available)


def trigger(node: LifecycleNode, transition_id: int = -1, label: str = "") -> tuple[bool, str]:
    """Run an available transition of `node` itself (by `label` when given, e.g. "shutdown" from
    any state, else by id): (success, reason); never raises RCLError."""
    tid, reason = resolve(node, transition_id, label)
    if tid is None:
        return False, reason
    name = TRANSITION_NAMES.get(tid, str(tid))
    run = {Transition.TRANSITION_CONFIGURE: node.trigger_configure,
           Transition.TRANSITION_CLEANUP: node.trigger_cleanup,
           Transition.TRANSITION_ACTIVATE: node.trigger_activate,
           Transition.TRANSITION_DEACTIVATE: node.trigger_deactivate}.get(tid, node.trigger_shutdown)
    try:
        result = run()
    except RCLError as exc:
        return False, f"transition {name} refused by the state machine: {exc}"
    if result != TransitionCallbackReturn.SUCCESS:
        return False, f"{name} returned {result.to_label()}"
    return True, ""


def guard_change_state(node: LifecycleNode) -> None:
    """Wrap the node's change_state service callback (call once, after LifecycleNode.__init__)."""
    service = node._service_change_state
    original = service.callback

    def guarded(request: ChangeState.Request, response: ChangeState.Response) -> ChangeState.Response:
        tid, reason = resolve(node, request.transition.id, request.transition.label)
        if tid is None:
            node.get_logger().warning(f"change_state refused: {reason}")
            response.success = False
            return response
        try:
            return original(request, response)
        except RCLError as exc:
            node.get_logger().warning(f"change_state refused by the state machine: {exc}")
            response.success = False
            return response

    service.callback = guarded
