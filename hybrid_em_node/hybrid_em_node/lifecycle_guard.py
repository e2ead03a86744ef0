"""Lifecycle requests that are refused, never fatal.

rclpy's ``LifecycleNode`` answers a ChangeState request for a transition that the current state
does not have (``activate`` on an active node: ``ros2 lifecycle set NODE activate`` run twice;
an unknown transition id) by raising ``RCLError: ... Transition is not registered`` out of the
service callback, which ends the node's executor and the process. :func:`guard_change_state`
puts a check in front of that callback: a transition the current state does not offer is
answered ``success=false`` and logged with the state and the transitions it offers; the node
stays where it was.
"""

from __future__ import annotations

from typing import Any

__all__ = ["available_transitions", "guard_change_state", "refusal"]


def available_transitions(node: Any) -> dict[int, str]:
    """The transitions the node's current state offers: id -> label."""
    return {int(t[0]): str(t[1]) for t in node._state_machine.available_transitions}


def refusal(state: str, available: dict[int, str], transition_id: int, label: str) -> str:
    """Why a ChangeState request is refused ('' if the current state offers it)."""
    if label:
        if label in available.values():
            return ""
        asked = f"transition {label!r}"
    else:
        if transition_id in available:
            return ""
        asked = f"transition id {transition_id}"
    offered = ", ".join(f"{lbl!r} ({i})" for i, lbl in sorted(available.items())) or "none"
    return f"{asked} refused: not available in state {state!r} (available: {offered})"


def guard_change_state(node: Any) -> None:
    """Wrap ``node``'s change_state service callback (a LifecycleNode with its communication
    interface): a transition not offered by the current state is answered ``success=false``
    and logged as a warning, never raised."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    service = node._service_change_state
    original = service.callback

    def guarded(request: Any, response: Any) -> Any:
        state = str(node._state_machine.current_state[1])
        why = refusal(state, available_transitions(node), int(request.transition.id),
                      str(request.transition.label))
        if not why:
            try:
                return original(request, response)
            except _rclpy.RCLError as exc:  # the state machine refused after all
                why = f"transition refused in state {state!r}: {' '.join(str(exc).split())}"
        node.get_logger().warning(f"change_state: {why}")
        response.success = False
        return response

    service.callback = guarded
