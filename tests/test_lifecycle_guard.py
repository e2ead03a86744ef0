"""Lifecycle misuse of the energy manager: every transition its state does not offer, asked by id
or by label over ``/energy_manager/change_state``, is answered ``success=false`` and the node
stays in its state and keeps serving (rclpy alone raises RCLError out of the service callback,
which ended the executor and the process: ``ros2 lifecycle set /energy_manager activate`` run
twice killed it)."""

from __future__ import annotations

import pytest
from ros_helpers import import_or_skip, lifecycle_call, lifecycle_state, lifecycle_transition

rclpy = import_or_skip("rclpy")
import_or_skip("hybrid_em_msgs.msg")

from hybrid_em_node.energy_manager import EnergyManagerNode  # noqa: E402
from hybrid_em_node.lifecycle_guard import refusal  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

NAME = "energy_manager"
#: The user transitions, by label and id, and an id no state machine has.
LABELS = {"configure": Transition.TRANSITION_CONFIGURE, "cleanup": Transition.TRANSITION_CLEANUP,
          "activate": Transition.TRANSITION_ACTIVATE,
          "deactivate": Transition.TRANSITION_DEACTIVATE, "shutdown": None}
IDS = list(range(0, 9)) + [Transition.TRANSITION_ON_CONFIGURE_SUCCESS, 99, 255]
#: How each state is reached from unconfigured, and the transitions it offers.
PATH = {"unconfigured": [], "inactive": ["configure"], "active": ["configure", "activate"],
        "finalized": ["shutdown"]}
OFFERS = {"unconfigured": {"configure", "shutdown"},
          "inactive": {"cleanup", "activate", "shutdown"},
          "active": {"deactivate", "shutdown"}, "finalized": set()}
#: The ids of the offered transitions (shutdown has one per state).
SHUTDOWN_ID = {"unconfigured": Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
               "inactive": Transition.TRANSITION_INACTIVE_SHUTDOWN,
               "active": Transition.TRANSITION_ACTIVE_SHUTDOWN}


def _offered_ids(state: str) -> set[int]:
    ids = {LABELS[lbl] for lbl in OFFERS[state] if LABELS[lbl] is not None}
    return ids | ({SHUTDOWN_ID[state]} if "shutdown" in OFFERS[state] else set())


def _request(label: str = "", transition_id: int = 0) -> ChangeState.Request:
    req = ChangeState.Request()
    req.transition.label = label
    req.transition.id = transition_id
    return req


@pytest.mark.parametrize("state", list(PATH))
def test_invalid_transitions_refused_from_each_state(ros_context, ros_executor, state) -> None:
    manager = EnergyManagerNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=300.0), Parameter("autostart", value=False)])
    client = rclpy.create_node("lifecycle_client", context=ros_context)
    for node in (manager, client):
        ros_executor.add_node(node)
    for label in PATH[state]:
        assert lifecycle_transition(ros_executor, client, NAME, label), label
    assert lifecycle_state(ros_executor, client, NAME) == state
    refused = [("label", lbl, _request(label=lbl)) for lbl in LABELS if lbl not in OFFERS[state]]
    refused += [("id", i, _request(transition_id=i)) for i in IDS if i not in _offered_ids(state)]
    assert refused
    for kind, what, req in refused:
        response = lifecycle_call(ros_executor, client, NAME, "change_state", req)
        assert response.success is False, (kind, what)
        assert lifecycle_state(ros_executor, client, NAME) == state, (kind, what)
    assert manager.active is (state == "active")
    if state == "inactive":  # still driven normally afterwards
        assert lifecycle_transition(ros_executor, client, NAME, "activate")
        assert lifecycle_state(ros_executor, client, NAME) == "active" and manager.active


def test_refusal_names_the_state_and_what_it_offers() -> None:
    offered = {Transition.TRANSITION_DEACTIVATE: "deactivate",
               Transition.TRANSITION_ACTIVE_SHUTDOWN: "shutdown"}
    assert refusal("active", offered, 0, "deactivate") == ""
    assert refusal("active", offered, Transition.TRANSITION_DEACTIVATE, "") == ""
    why = refusal("active", offered, 0, "activate")
    assert why.startswith("transition 'activate' refused: not available in state 'active'")
    assert "'deactivate' (4)" in why and "'shutdown' (7)" in why
    assert "transition id 99 refused" in refusal("active", offered, 99, "")
    assert refusal("finalized", {}, 1, "").endswith("(available: none)")
