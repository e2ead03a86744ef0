"""The fault plan of a fault flight, and the seeded decisions of its message relay (ROS-free).

A fault flight (``flight --kill ... --drop ... --delay ...``) injects three kinds of fault:

- ``--kill NODE@STEP[+RESTART_S]``: SIGKILL a node's process when the flight reaches STEP (the
  first state of that step or a later one), and start it again RESTART_S wall seconds later
  (without ``+RESTART_S`` it stays dead). A node may be killed more than once, at increasing
  steps; the plant only with a restart, since without it the flight cannot end.
- ``--drop TOPIC=FRACTION``: that fraction of the topic's messages never reaches its consumer.
- ``--delay TOPIC=MS``: each message reaches its consumer MS milliseconds late.

Drops and delays act on one link (the topic's publisher to its consumer) through a relay;
:class:`Link` holds the relay's decision for each message, drawn from a generator seeded by the
plan's seed and the topic, so a flight's sequence of drops is the same on every run. The
consumer reads ``/faults<topic>`` instead (:func:`remap_args`), which the relay publishes.

:class:`FaultSupervisor` carries out the kills: it SIGKILLs a node's process by PID when the
flight reaches the kill's step, restarts it with the same command after the delay (a recorder
with a new bag directory, ``bag-2``, ``bag-3``...), and keeps the record of what happened. How
the step is known and how a restarted node is brought up are the caller's (the launcher's ROS
probe), so the bookkeeping is tested without DDS.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any

from hybrid_em import names

from .processes import Child, FlightError, kill, restart
from .readiness import Endpoint

#: Node processes a kill may name.
NODES = ("energy_manager", "plant_sim", "flight_plan", "recorder")
#: Largest delay accepted (ms): beyond it a message is as good as dropped.
MAX_DELAY_MS = 60_000.0
#: Prefix of the topic a link's consumer is remapped to.
RELAY_PREFIX = "/faults"
#: Links a relay can serve: the control loop's two, topic -> the process that consumes it.
RELAY_CONSUMERS = {names.absolute(names.STATE_TOPIC): names.ENERGY_MANAGER_NODE,
                   names.absolute(names.SETPOINT_TOPIC): names.PLANT_NODE}


class FaultPlanError(ValueError):
    """A fault specification that cannot be flown; the message names the option and the rule."""


def _topic(name: str) -> str:
    return name if name.startswith("/") else "/" + name


@dataclass(frozen=True)
class Kill:
    """SIGKILL ``node`` when the flight reaches ``step``; restart it ``restart_s`` later."""

    node: str
    step: int
    restart_s: float | None = None
    """Wall seconds from the kill to the restart; None: never restarted."""

    def __post_init__(self) -> None:
        if self.node not in NODES:
            raise FaultPlanError(f"--kill {self.node}: node must be one of {list(NODES)}")
        if isinstance(self.step, bool) or not isinstance(self.step, int) or self.step < 0:
            raise FaultPlanError(f"--kill {self.node}@{self.step}: STEP must be an integer >= 0")
        if self.restart_s is not None and not (math.isfinite(self.restart_s)
                                               and self.restart_s >= 0):
            raise FaultPlanError(f"--kill {self}: RESTART_S must be a finite number >= 0")

    @classmethod
    def parse(cls, text: str) -> Kill:
        """``NODE@STEP`` or ``NODE@STEP+RESTART_S``."""
        node, at, rest = text.strip().partition("@")
        if not at or not node:
            raise FaultPlanError(f"--kill {text!r}: must be NODE@STEP[+RESTART_S]")
        step_text, plus, restart_text = rest.partition("+")
        try:
            step = int(step_text)
        except ValueError:
            raise FaultPlanError(f"--kill {text!r}: STEP {step_text!r} must be an integer "
                                 ">= 0") from None
        restart: float | None = None
        if plus:
            try:
                restart = float(restart_text)
            except ValueError:
                raise FaultPlanError(f"--kill {text!r}: RESTART_S {restart_text!r} must be a "
                                     "number of seconds >= 0") from None
        return cls(node, step, restart)

    def __str__(self) -> str:
        tail = "" if self.restart_s is None else f"+{self.restart_s:g}"
        return f"{self.node}@{self.step}{tail}"


@dataclass(frozen=True)
class LinkFault:
    """What the relay does to one topic's messages."""

    topic: str
    """Fully qualified topic name."""
    drop_fraction: float = 0.0
    """Share of the messages dropped, in [0, 1]."""
    delay_ms: float = 0.0
    """Delay of every message that is not dropped (ms)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.drop_fraction) and 0.0 <= self.drop_fraction <= 1.0):
            raise FaultPlanError(f"--drop {self.topic}={self.drop_fraction}: FRACTION must be "
                                 "in [0, 1]")
        if not (math.isfinite(self.delay_ms) and 0.0 <= self.delay_ms <= MAX_DELAY_MS):
            raise FaultPlanError(f"--delay {self.topic}={self.delay_ms}: MS must be in "
                                 f"[0, {MAX_DELAY_MS:g}]")


def _assignment(option: str, text: str) -> tuple[str, float]:
    topic, eq, value = text.strip().partition("=")
    if not eq or not topic:
        raise FaultPlanError(f"{option} {text!r}: must be TOPIC=VALUE")
    try:
        number = float(value)
    except ValueError:
        raise FaultPlanError(f"{option} {text!r}: {value!r} is not a number") from None
    return _topic(topic), number


@dataclass(frozen=True)
class FaultPlan:
    """Every fault of a flight: kills in the order they may fire, and one fault per link."""

    kills: tuple[Kill, ...] = ()
    links: tuple[LinkFault, ...] = ()
    seed: int = 0
    """Seed of the relay's drop decisions."""

    def __post_init__(self) -> None:
        by_node: dict[str, list[Kill]] = {}
        for k in self.kills:
            by_node.setdefault(k.node, []).append(k)
        for node, kills in by_node.items():
            for earlier, later in pairwise(kills):
                if earlier.restart_s is None:
                    raise FaultPlanError(f"--kill {later}: {node} is not restarted after "
                                         f"--kill {earlier}, so it cannot be killed again")
                if later.step <= earlier.step:
                    raise FaultPlanError(f"--kill {later}: STEP must be above the previous "
                                         f"kill of {node} ({earlier.step})")
            if node == "plant_sim" and any(k.restart_s is None for k in kills):
                raise FaultPlanError("--kill plant_sim@STEP needs +RESTART_S: without the "
                                     "plant the flight cannot end")
        topics = [f.topic for f in self.links]
        if len(set(topics)) != len(topics):
            raise FaultPlanError(f"links: a topic given twice in {topics}")

    @classmethod
    def from_options(cls, kills: Iterable[str] = (), drops: Iterable[str] = (),
                     delays: Iterable[str] = (), seed: int = 0,
                     topics: Sequence[str] | None = None) -> FaultPlan:
        """From the command line's ``--kill``, ``--drop`` and ``--delay`` values (each option
        repeatable; a drop and a delay of one topic make one link fault). ``topics``: the
        topics a relay can serve (None: any)."""
        parsed = tuple(Kill.parse(k) for k in kills)
        # Kills of different nodes may come in any order; per node, in the order given.
        ordered = tuple(sorted(parsed, key=lambda k: k.step))
        per_topic: dict[str, dict[str, float]] = {}
        for option, key, values in (("--drop", "drop_fraction", drops),
                                    ("--delay", "delay_ms", delays)):
            for text in values:
                topic, number = _assignment(option, text)
                if topics is not None and topic not in topics:
                    raise FaultPlanError(f"{option} {text!r}: topic must be one of "
                                         f"{list(topics)}")
                entry = per_topic.setdefault(topic, {})
                if key in entry:
                    raise FaultPlanError(f"{option} {topic}: given twice")
                entry[key] = number
        links = tuple(LinkFault(topic, **values) for topic, values in per_topic.items())
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise FaultPlanError(f"--seed {seed!r}: must be an integer >= 0")
        return cls(ordered, links, seed)

    def __bool__(self) -> bool:
        return bool(self.kills or self.links)

    def check_steps(self, n_steps: int) -> None:
        """FaultPlanError for a kill at a step the flight never reaches (steps 0 to
        ``n_steps``, the final state's)."""
        for k in self.kills:
            if k.step > n_steps:
                raise FaultPlanError(f"--kill {k}: STEP {k.step} is beyond the mission "
                                     f"(steps 0-{n_steps}; the final state is step {n_steps})")

    def link(self, topic: str) -> LinkFault | None:
        """The fault of ``topic``'s link, or None."""
        return next((f for f in self.links if f.topic == _topic(topic)), None)

    def describe(self) -> list[str]:
        """One line per fault, as given on the command line."""
        lines = [f"--kill {k}" for k in self.kills]
        for f in self.links:
            if f.drop_fraction:
                lines.append(f"--drop {f.topic}={f.drop_fraction:g}")
            if f.delay_ms:
                lines.append(f"--delay {f.topic}={f.delay_ms:g}")
        return lines


@dataclass
class Link:
    """The relay's decisions on one link: drop or pass each message, and the counts so far."""

    fault: LinkFault
    seed: int = 0
    received: int = 0
    dropped: int = 0
    forwarded: int = 0
    """Passed on (after the delay, if any)."""
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # A string seed is hashed with SHA-512 by random: the same on every run and platform.
        self._rng = random.Random(f"{self.seed}:{self.fault.topic}")

    def decide(self) -> float | None:
        """For the next message: None to drop it, else the delay to pass it on after (s).
        One draw per message, whatever the fraction, so a seed fixes the whole sequence."""
        self.received += 1
        draw = self._rng.random()
        if draw < self.fault.drop_fraction:
            self.dropped += 1
            return None
        return self.fault.delay_ms * 1e-3

    def report(self) -> dict[str, Any]:
        """For the summary's ``faults``."""
        return {"topic": self.fault.topic, "drop_fraction": self.fault.drop_fraction,
                "delay_ms": self.fault.delay_ms, "received": self.received,
                "dropped": self.dropped,
                "delayed": self.forwarded if self.fault.delay_ms > 0 else 0,
                "forwarded": self.forwarded}


# ---------------------------------------------------------------------------- relay topology


def relayed(topic: str) -> str:
    """The topic a link's consumer reads instead of ``topic``."""
    return RELAY_PREFIX + _topic(topic)


def remap_args(plan: FaultPlan) -> dict[str, list[str]]:
    """``--ros-args`` remappings per process: each link's consumer reads the relay."""
    out: dict[str, list[str]] = {}
    for f in plan.links:
        out.setdefault(RELAY_CONSUMERS[f.topic], []).extend(
            ["-r", f"{f.topic}:={relayed(f.topic)}"])
    return out


def relay_endpoints(plan: FaultPlan, base: Mapping[str, tuple[Endpoint, ...]], probe: str
                    ) -> dict[str, tuple[Endpoint, ...]]:
    """The readiness endpoints with the plan's relays: a consumer's subscription on the relayed
    topic, and the relay's subscription and publisher (under the ``probe`` node's name)."""
    out = dict(base)
    relays: list[Endpoint] = []
    for f in plan.links:
        consumer = RELAY_CONSUMERS[f.topic]
        out[consumer] = tuple(
            Endpoint(e.node, e.kind, relayed(e.topic))
            if e.kind == "subscription" and e.topic == f.topic else e
            for e in out[consumer])
        relays += [Endpoint(probe, "subscription", f.topic),
                   Endpoint(probe, "publisher", relayed(f.topic))]
    out[probe] = tuple(relays)
    return out


# ---------------------------------------------------------------------------- kills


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
    """What the restarted node's bring-up did (the energy manager's lifecycle)."""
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
    current: dict[str, Child]
    """The running (or last) process of each node."""
    cmds: dict[str, list[str]]
    env: dict[str, str]
    log_dir: Path
    run_dir: Path
    t0: float
    step: Callable[[], int] = lambda: -1
    """The flight's step as last seen (-1: none yet)."""
    bring_up: Callable[[str], str] | None = None
    """Called with a node's name after it was restarted; returns what it did (the energy
    manager's lifecycle transitions)."""
    events: list[KillEvent] = field(default_factory=list)
    children: list[Child] = field(default_factory=list)
    """Every process started, in order (killed ones included), for the final stop."""
    bags: list[Path] = field(default_factory=list)
    """Every bag directory a recorder wrote, in order."""
    killed_bags: list[Path] = field(default_factory=list)
    """Bags whose recorder was SIGKILLed (to repair)."""

    def __post_init__(self) -> None:
        self.events = [KillEvent(k) for k in self.plan.kills]
        self._generation: dict[str, int] = {}
        self.busy = False
        """True while a restarted node is brought up (its callbacks must not poll again)."""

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

    def poll(self, restarts: bool = True, now: float | None = None) -> None:
        """Fire the kills whose step is reached and (``restarts``) the restarts that are due;
        never re-entered while a restarted node is brought up."""
        if self.busy:
            return
        now = time.monotonic() if now is None else now
        step = self.step()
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
        e.exit_code = kill(self.current[e.kill.node])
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
        if self.bring_up is not None:
            self.busy = True
            try:
                e.lifecycle = self.bring_up(node)
            finally:
                self.busy = False

    def finished(self, final_at: float | None, grace_s: float, now: float) -> bool:
        """Whether the flight is over: the current recorder exited after the final state, or the
        final state was seen (monotonic ``final_at``) with no recorder left or to come, or
        ``grace_s`` ago (a recorder restarted too late never sees it)."""
        if self.current["recorder"].popen.poll() == 0:
            return True
        gone = "recorder" in self.down() and not self.restart_pending("recorder")
        return final_at is not None and (gone or now - final_at >= grace_s)

    def report(self, links: Iterable[Link] = (), flights_seen: int = 0) -> dict[str, Any]:
        """The summary's ``faults``, as injected (with the relays' ``links`` counts)."""
        return {"plan": self.plan.describe(), "seed": self.plan.seed,
                "kills": [e.report() for e in self.events],
                "links": [link.report() for link in links],
                "plant_flights_seen": flights_seen,
                "bags": [str(b) for b in self.bags]}
