"""Fault injection in a flight of separate processes: the launcher's relay and kill schedule.

The plan (what to kill when, what to drop or delay) is the core's
:class:`hybrid_em.faults.FaultPlan`; this module carries it out with the launcher's graph probe
node (:class:`graph_readiness.GraphProbe`):

- **relay**: a link's consumer subscribes to ``/faults<topic>`` instead of ``<topic>`` (a
  ``--ros-args -r`` remapping on its command line), and the probe republishes the topic's
  serialized messages there, dropped or delayed as the plan's seeded decisions say. Only the
  consumer's side is remapped, so the recorder (and the probe's step watch) still see every
  message as it was sent: the bag is the truth of the flight, not what the consumer got.
- **step watch**: the probe subscribes to the plant's states to know the flight's step;
- **kills**: :class:`FaultSupervisor` SIGKILLs a node's process by PID when the flight reaches
  the kill's step, and restarts it with the same command after the delay (the energy manager is
  then configured and activated again through its lifecycle services; a recorder gets a new bag
  directory, ``bag-2``, ``bag-3``...).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hybrid_em.faults import FaultPlan, Kill, Link
from hybrid_em.processes import Child, FlightError, kill, restart

from . import interfaces
from .graph_readiness import Endpoint, GraphProbe, activate_managed

#: Prefix of the topic a link's consumer is remapped to.
RELAY_PREFIX = "/faults"


def _topic(name: str) -> str:
    return name if name.startswith("/") else "/" + name


STATE, SETPOINT = _topic(interfaces.STATE_TOPIC), _topic(interfaces.SETPOINT_TOPIC)


@dataclass(frozen=True)
class Relayable:
    """A topic the relay can serve: its consumer process and message type."""

    consumer: str
    """The process whose subscription is remapped to the relay."""
    msg_type: Callable[[], type[Any]]
    """The message class (imported when used)."""


def _state_type() -> type[Any]:
    from hybrid_em_msgs.msg import AircraftState

    return AircraftState


def _setpoint_type() -> type[Any]:
    from hybrid_em_msgs.msg import PowerSplitSetpoint

    return PowerSplitSetpoint


#: Topics with a relay: the control loop's two links.
RELAYABLE: dict[str, Relayable] = {
    STATE: Relayable("energy_manager", _state_type),
    SETPOINT: Relayable("plant_sim", _setpoint_type),
}


def relayed(topic: str) -> str:
    """The topic a link's consumer reads instead of ``topic``."""
    return RELAY_PREFIX + _topic(topic)


def remap_args(plan: FaultPlan) -> dict[str, list[str]]:
    """``--ros-args`` remappings per process: each link's consumer reads the relay."""
    out: dict[str, list[str]] = {}
    for f in plan.links:
        out.setdefault(RELAYABLE[f.topic].consumer, []).extend(
            ["-r", f"{f.topic}:={relayed(f.topic)}"])
    return out


def endpoints(plan: FaultPlan, base: dict[str, tuple[Endpoint, ...]], probe_name: str
              ) -> dict[str, tuple[Endpoint, ...]]:
    """The readiness endpoints with the plan's relays: a consumer's subscription on the relayed
    topic, and the probe's subscription and publisher (under the probe's name)."""
    out = {name: tuple(e for e in eps) for name, eps in base.items()}
    relays: list[Endpoint] = []
    for f in plan.links:
        consumer = RELAYABLE[f.topic].consumer
        out[consumer] = tuple(
            Endpoint(e.node, e.kind, relayed(e.topic))
            if e.kind == "subscription" and e.topic == f.topic else e
            for e in out[consumer])
        relays += [Endpoint(probe_name, "subscription", f.topic),
                   Endpoint(probe_name, "publisher", relayed(f.topic))]
    out[probe_name] = tuple(relays)
    return out


class Relay:
    """Republishes one topic's serialized messages to its relayed topic, dropped or delayed."""

    def __init__(self, probe: GraphProbe, link: Link) -> None:
        self.link = link
        self._node = probe.node
        msg_type = RELAYABLE[link.fault.topic].msg_type()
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
        self._t = _state_type()
        self._sub = probe.node.create_subscription(self._t, STATE, self._on_state,
                                                   interfaces.qos("stream"))

    def _on_state(self, msg: Any) -> None:
        step = int(msg.step)
        if self.flights == 0 or step < self.step:
            self.flights += 1
            self.final_at = None
        self.step = step
        if bool(msg.final) and self.final_at is None:
            self.final_at = time.monotonic()
        if self.on_state is not None:
            self.on_state()


@dataclass
class KillEvent:
    """A kill of the plan, as it happened (times in s since the launch)."""

    kill: Kill
    killed_at_s: float | None = None
    killed_at_step: int | None = None
    exit_code: int | None = None
    restart_due: float | None = None
    """Monotonic time of the restart, while it is pending."""
    restarted_at_s: float | None = None
    lifecycle: str = ""
    """What the restarted energy manager's bring-up did."""
    bag: str = ""
    """A restarted recorder's new bag directory."""

    def report(self) -> dict[str, Any]:
        k = self.kill
        return {"kind": "kill", "node": k.node, "step": k.step, "restart_s": k.restart_s,
                "fired": self.killed_at_s is not None, "killed_at_s": self.killed_at_s,
                "killed_at_step": self.killed_at_step, "exit_code": self.exit_code,
                "restarted_at_s": self.restarted_at_s,
                **({"lifecycle": self.lifecycle} if self.lifecycle else {}),
                **({"bag": self.bag} if self.bag else {})}


@dataclass
class FaultSupervisor:
    """Fires the plan's kills and restarts; knows which process of each name is current."""

    plan: FaultPlan
    probe: GraphProbe
    current: dict[str, Child]
    """The running (or last) process of each node."""
    cmds: dict[str, list[str]]
    env: dict[str, str]
    log_dir: Path
    run_dir: Path
    t0: float
    deadline: float
    events: list[KillEvent] = field(default_factory=list)
    children: list[Child] = field(default_factory=list)
    """Every process started, in order (killed ones included), for the final stop."""
    bags: list[Path] = field(default_factory=list)
    """Every bag directory a recorder wrote, in order."""
    killed_bags: list[Path] = field(default_factory=list)
    """Bags whose recorder was SIGKILLed (to repair)."""
    relays: list[Relay] = field(default_factory=list)
    watch: StepWatch | None = None

    def __post_init__(self) -> None:
        self.events = [KillEvent(k) for k in self.plan.kills]
        self._generation: dict[str, int] = {}
        self._busy = False

    def start_relays(self) -> None:
        """The relays and the step watch (before any state is published)."""
        self.relays = [Relay(self.probe, Link(f, self.plan.seed)) for f in self.plan.links]
        self.watch = StepWatch(self.probe, self._on_state)

    def _on_state(self) -> None:
        # Kills only: a restart may bring up an energy manager, which spins the probe, and a
        # spin inside the probe's own callback would never see the replies.
        if not self._busy:
            self.poll(restarts=False)

    def down(self) -> set[str]:
        """Nodes killed and not (yet) restarted."""
        return {e.kill.node for e in self.events
                if e.killed_at_s is not None and e.restarted_at_s is None}

    def restart_pending(self, node: str) -> bool:
        return any(e.kill.node == node and e.restart_due is not None for e in self.events)

    def check(self) -> None:
        """Raise FlightError when a process that should be running exited with an error."""
        down = self.down()
        for name, c in self.current.items():
            rc = c.popen.poll()
            if name not in down and rc not in (None, 0):
                raise FlightError(f"{c.name} exited with {rc}:\n{c.tail()}")

    def poll(self, restarts: bool = True) -> None:
        """Fire the kills whose step is reached and (``restarts``) the restarts that are due;
        never from inside a callback of the probe's executor with ``restarts``."""
        if self._busy:
            return
        now = time.monotonic()
        step = -1 if self.watch is None else self.watch.step
        down = self.down()
        for e in self.events:
            node = e.kill.node
            if e.killed_at_s is None and step >= e.kill.step and node not in down \
                    and self._first_pending(node) is e:
                self._kill(e, step, now)
                down.add(node)
            elif restarts and e.restart_due is not None and now >= e.restart_due:
                self._restart(e)

    def _first_pending(self, node: str) -> KillEvent | None:
        return next((e for e in self.events if e.kill.node == node and e.killed_at_s is None),
                    None)

    def _kill(self, e: KillEvent, step: int, now: float) -> None:
        child = self.current[e.kill.node]
        e.exit_code = kill(child)
        e.killed_at_s, e.killed_at_step = time.monotonic() - self.t0, step
        if e.kill.node == "recorder":
            self.killed_bags.append(self.bags[-1])
        if e.kill.restart_s is not None:
            e.restart_due = now + e.kill.restart_s

    def _restart(self, e: KillEvent) -> None:
        e.restart_due = None
        node = e.kill.node
        gen = self._generation[node] = self._generation.get(node, 1) + 1
        cmd = list(self.cmds[node])
        if node == "recorder":
            bag = self.run_dir / f"bag-{gen}"
            cmd = [f"bag_path:={bag}" if a.startswith("bag_path:=") else a for a in cmd]
            self.bags.append(bag)
            e.bag = str(bag)
        child = restart(self.current[node], cmd, self.env, self.log_dir, gen)
        self.current[node] = child
        self.children.append(child)
        e.restarted_at_s = time.monotonic() - self.t0
        if node == "energy_manager":
            # A new process starts unconfigured: bring it up as at the launch.
            self._busy = True
            try:
                e.lifecycle = activate_managed(self.probe, node, self.deadline, self.check)
            finally:
                self._busy = False

    def report(self) -> dict[str, Any]:
        """The summary's ``faults``, as injected (the counts of the relays included)."""
        return {"plan": self.plan.describe(), "seed": self.plan.seed,
                "kills": [e.report() for e in self.events],
                "links": [r.link.report() for r in self.relays],
                "plant_flights_seen": 0 if self.watch is None else self.watch.flights,
                "bags": [str(b) for b in self.bags]}
