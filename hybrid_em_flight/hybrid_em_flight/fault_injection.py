"""Fault injection in a flight of separate processes: the launcher probe's relays and step watch.

The plan (what to kill when, what to drop or delay) and the kill bookkeeping are ROS-free
(:mod:`hybrid_em_flight.faults`: :class:`~hybrid_em_flight.faults.FaultPlan`,
:class:`~hybrid_em_flight.faults.FaultSupervisor`); this module gives them the ROS side, on the
launcher's graph probe node (:class:`graph_readiness.GraphProbe`):

- **relay**: a link's consumer subscribes to ``/faults<topic>`` instead of ``<topic>`` (a
  ``--ros-args -r`` remapping on its command line), and the probe republishes the topic's
  serialized messages there, dropped or delayed as the plan's seeded decisions say. Only the
  consumer's side is remapped, so the recorder (and the probe's step watch) still see every
  message as it was sent: the bag is the truth of the flight, not what the consumer got.
- **step watch**: the probe subscribes to the plant's states to know the flight's step, and
  fires a kill the moment its step is seen.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hybrid_em.flight_identity import FlightFollower, state_identity
from hybrid_em_ros import interfaces

from .faults import RELAY_CONSUMERS, FaultPlan, FaultSupervisor, Link, relayed
from .flight_setup import LEAD_PARAMETER, SETPOINT, STATE
from .graph_readiness import GraphProbe, activate_managed
from .processes import Child


def _state_type() -> type[Any]:
    from hybrid_em_msgs.msg import AircraftState

    return AircraftState


def _setpoint_type() -> type[Any]:
    from hybrid_em_msgs.msg import PowerSplitSetpoint

    return PowerSplitSetpoint


#: Topics with a relay (RELAY_CONSUMERS of .faults): their message classes, imported when used.
RELAYABLE: dict[str, Callable[[], type[Any]]] = {STATE: _state_type, SETPOINT: _setpoint_type}
assert set(RELAYABLE) == set(RELAY_CONSUMERS), "the relayed topics are .faults'"


class Relay:
    """Republishes one topic's serialized messages to its relayed topic, dropped or delayed."""

    def __init__(self, probe: GraphProbe, link: Link) -> None:
        self.link = link
        self._node = probe.node
        msg_type = RELAYABLE[link.fault.topic]()
        stream = interfaces.qos("stream")
        self._pub = self._node.create_publisher(msg_type, relayed(link.fault.topic), stream)
        self._sub = self._node.create_subscription(msg_type, link.fault.topic, self._on_message,
                                                   stream, raw=True)
        self._spent: list[Any] = []
        """One-shot timers that fired: destroyed at the next message (not in their callback)."""

    def _on_message(self, data: bytes) -> None:
        for timer in self._spent:
            self._node.destroy_timer(timer)
        self._spent.clear()
        delay = self.link.decide()
        if delay is None:
            return
        if delay <= 0.0:
            self._forward(data)
            return
        timer: Any = None

        def due() -> None:
            timer.cancel()
            self._spent.append(timer)
            self._forward(data)

        timer = self._node.create_timer(delay, due)

    def _forward(self, data: bytes) -> None:
        self._pub.publish(data)
        self.link.forwarded += 1


class StepWatch:
    """The flight's progress as the probe sees the plant's states: the step, the final state,
    and how many flights the plant started (a restarted plant starts again at step 0)."""

    def __init__(self, probe: GraphProbe, on_state: Callable[[], None] | None = None) -> None:
        self.on_state = on_state
        """Called after each state (the supervisor fires a kill the moment its step is seen)."""
        self.step = -1
        """The step of the last state seen (-1: none yet)."""
        self.final_at: float | None = None
        """Monotonic time the final state was first seen."""
        self.flights = 0
        self.follower = FlightFollower()
        """The flight watched: a foreign state (flight_id, fingerprint, NaN) is not counted."""
        self.foreign = 0
        self._sub = probe.node.create_subscription(_state_type(), STATE, self._on_state,
                                                   interfaces.qos("stream"))

    def _on_state(self, msg: Any) -> None:
        if not self.follower.follows(state_identity(msg)):
            self.foreign += 1
            return
        step = int(msg.step)
        if self.flights == 0 or step < self.step:
            self.flights += 1
            self.final_at = None
        self.step = step
        if bool(msg.final) and self.final_at is None:
            self.final_at = time.monotonic()
        if self.on_state is not None:
            self.on_state()


class FaultInjection:
    """The ROS-free supervisor with the probe's relays and step watch (started before any state
    is published); a restarted energy manager is configured and activated again."""

    def __init__(self, plan: FaultPlan, probe: GraphProbe, cmds: dict[str, list[str]],
                 env: dict[str, str], log_dir: Path, run_dir: Path, t0: float, deadline: float,
                 children: list[Child], bags: list[Path]) -> None:
        self.probe = probe
        self.relays = [Relay(probe, Link(f, plan.seed)) for f in plan.links]
        self.watch = StepWatch(probe, self._on_state)

        def bring_up(node: str) -> str:
            if node != "energy_manager":
                return ""
            return activate_managed(probe, node, deadline, self.supervisor.check)

        from rcl_interfaces.srv import SetParameters

        self._released = False
        # Made now, so that the plant's service is discovered long before a kill needs it.
        self._set_parameters = probe.node.create_client(SetParameters,
                                                        "/plant_sim/set_parameters")
        self._pending: list[Any] = []
        """The plant's answers to the release (kept so that they are not collected)."""
        self.supervisor = FaultSupervisor(plan, {}, cmds, env, log_dir, run_dir, t0,
                                          step=lambda: self.watch.step, bring_up=bring_up,
                                          children=children, bags=bags)

    def _on_state(self) -> None:
        # Kills only: a restart may bring up an energy manager, which spins the probe, and a
        # spin inside the probe's own callback would never see the replies.
        self.supervisor.poll(restarts=False)
        self._release_plant_if_recorder_gone()

    def _release_plant_if_recorder_gone(self) -> None:
        """A recorder killed for good: the plant stops waiting for it (recorder_lead 0, sent
        without waiting for the answer, from inside a callback), and a restarted plant starts
        without the wait."""
        gone = any(e.kill.node == "recorder" and e.killed_at_s is not None
                   and e.kill.restart_s is None for e in self.supervisor.events)
        if not gone or self._released:
            return
        self._released = True
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        lead = f"{LEAD_PARAMETER}:="
        cmds = self.supervisor.cmds
        cmds["plant_sim"] = [f"{lead}0" if a.startswith(lead) else a for a in cmds["plant_sim"]]
        value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=0)
        self._pending.append(self._set_parameters.call_async(SetParameters.Request(
            parameters=[Parameter(name=LEAD_PARAMETER, value=value)])))

    def report(self) -> dict[str, Any]:
        return self.supervisor.report([r.link for r in self.relays], self.watch.flights)
