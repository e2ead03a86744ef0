"""The readiness policies without DDS: the graph waits (a fake graph), the retry schedule of a
request, and the lifecycle steps that bring a managed node to active."""

from __future__ import annotations

import time
from itertools import islice
from types import SimpleNamespace

import pytest
from hybrid_em_flight.readiness import (
    Endpoint,
    ReadinessError,
    Retry,
    lifecycle_done,
    lifecycle_step,
    missing_endpoints,
    spin_until,
    wait_for_endpoints,
)


class FakeGraph:
    """Endpoints by (kind, topic): the node names that have one."""

    def __init__(self, pubs: dict[str, list[str]], subs: dict[str, list[str]]) -> None:
        self.pubs, self.subs = pubs, subs

    def get_publishers_info_by_topic(self, topic_name: str) -> list[SimpleNamespace]:
        return [SimpleNamespace(node_name=n) for n in self.pubs.get(topic_name, [])]

    def get_subscriptions_info_by_topic(self, topic_name: str) -> list[SimpleNamespace]:
        return [SimpleNamespace(node_name=n) for n in self.subs.get(topic_name, [])]


EXPECTED = [Endpoint("plant_sim", "publisher", "/aircraft/state"),
            Endpoint("energy_manager", "subscription", "/aircraft/state"),
            Endpoint("recorder", "subscription", "/aircraft/state"),
            Endpoint("energy_manager", "publisher", "/energy_manager/setpoint")]


def test_the_error_names_each_missing_endpoint_and_no_other() -> None:
    graph = FakeGraph(pubs={"/aircraft/state": ["plant_sim"]},
                      subs={"/aircraft/state": ["recorder", "someone_else"]})
    assert missing_endpoints(graph, EXPECTED) == [EXPECTED[1], EXPECTED[3]]
    with pytest.raises(ReadinessError) as err:
        wait_for_endpoints(graph, EXPECTED, deadline=time.monotonic(), what="the test nodes")
    assert str(err.value) == (
        "the test nodes not ready in time: missing energy_manager's subscription on "
        "/aircraft/state, energy_manager's publisher on /energy_manager/setpoint")


def test_wait_returns_once_everything_is_there_and_runs_the_check() -> None:
    graph = FakeGraph(pubs={"/aircraft/state": ["plant_sim"],
                            "/energy_manager/setpoint": ["energy_manager"]},
                      subs={"/aircraft/state": ["energy_manager", "recorder"]})
    checks = []
    t = wait_for_endpoints(graph, EXPECTED, deadline=time.monotonic() + 5.0,
                           check=lambda: checks.append(1))
    assert t <= time.monotonic() and checks == [1]

    def died() -> None:
        raise RuntimeError("recorder exited with 1")

    with pytest.raises(RuntimeError, match="recorder exited"):
        wait_for_endpoints(graph, EXPECTED, deadline=time.monotonic() + 5.0, check=died)


def test_retry_waits_grow_to_their_cap() -> None:
    assert list(islice(Retry().waits(), 7)) == [0.05, 0.1, 0.2, 0.4, 0.8, 1.0, 1.0]
    assert list(islice(Retry(0.5, 1.0, 0.5).waits(), 3)) == [0.5, 0.5, 0.5]
    with pytest.raises(ValueError, match="first_s=2.0: must be > 0 and <= max_s=1.0"):
        Retry(first_s=2.0)
    with pytest.raises(ValueError, match="factor=0.5: must be >= 1"):
        Retry(factor=0.5)


def test_lifecycle_steps_towards_active() -> None:
    assert lifecycle_step("em", "unconfigured") == "configure"
    assert lifecycle_step("em", "inactive") == "activate"
    assert lifecycle_step("em", "active") is None
    assert lifecycle_step("em", "configuring") == "wait"
    with pytest.raises(ReadinessError, match="em: lifecycle state 'finalized'; expected "
                                             "unconfigured, inactive or active"):
        lifecycle_step("em", "finalized")
    assert lifecycle_done("unconfigured") == "configure, activate"
    assert lifecycle_done("inactive") == "activate"
    assert lifecycle_done("active") == "already active"


def test_spin_until_spins_to_done_or_the_deadline_and_runs_the_check() -> None:
    spins: list[float] = []
    assert spin_until(lambda: len(spins) == 3, time.monotonic() + 60.0, spins.append,
                      poll_s=0.5)
    assert spins == [0.5, 0.5, 0.5]
    assert not spin_until(lambda: False, time.monotonic() - 1.0, spins.append)
    assert len(spins) == 3  # past its deadline: no spin at all

    def failing() -> None:
        raise RuntimeError("a child exited")

    with pytest.raises(RuntimeError, match="a child exited"):
        spin_until(lambda: False, time.monotonic() + 60.0, spins.append, failing)
