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
plan's seed and the topic, so a flight's sequence of drops is the same on every run.
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

#: Node processes a kill may name.
NODES = ("energy_manager", "plant_sim", "flight_plan", "recorder")
#: Largest delay accepted (ms): beyond it a message is as good as dropped.
MAX_DELAY_MS = 60_000.0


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
