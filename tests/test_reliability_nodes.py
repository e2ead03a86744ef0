"""Reliability of the nodes: one line and exit status 2 for every bad start-up input
of the installed executables, a plant at delta = 300 s and an energy manager at 60 s detected
in-process, and the states marked with their flight and scenario.

Each test flies one failure scenario; its docstring says what the code does in it.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from ros_helpers import import_or_skip, spin_until

rclpy = import_or_skip("rclpy")
import_or_skip("hybrid_em_msgs.msg")
plant_node = import_or_skip("plant_sim.node")

from hybrid_em_node.energy_manager import EnergyManagerNode  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from hybrid_em.params import load_scenario  # noqa: E402
from hybrid_em.plant.consistency import scenario_fingerprint  # noqa: E402
from hybrid_em_msgs.msg import AircraftState  # noqa: E402
from hybrid_em_ros import interfaces  # noqa: E402


def _executable(package: str, name: str) -> Path:
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix(package)) / "lib" / package / name


EXECUTABLES = {"energy_manager": _executable("hybrid_em_node", "energy_manager"),
               "plant_sim": _executable("plant_sim", "plant_sim")}


def _files(tmp: Path) -> dict[str, Path]:
    """Bad params files: corrupt YAML, empty, without this node's section."""
    corrupt, empty, other = tmp / "corrupt.yaml", tmp / "empty.yaml", tmp / "other.yaml"
    corrupt.write_text("energy_manager: {ros__parameters: [\n")
    empty.write_text("# nothing but a comment\n")
    other.write_text("recorder:\n  ros__parameters:\n    bag_path: x\n")
    return {"corrupt": corrupt, "empty": empty, "other": other}


def _cases(tmp: Path) -> list[tuple[str, str, list[str], str]]:
    """(case, executable, ROS arguments, what the one line must say)."""
    f = _files(tmp)
    out = []
    for exe in EXECUTABLES:
        out += [
            ("params file missing", exe, ["--params-file", str(tmp / "none.yaml")],
             "no such file"),
            ("params file corrupt", exe, ["--params-file", str(f["corrupt"])],
             "not a readable YAML file"),
            ("params file empty", exe, ["--params-file", str(f["empty"])], "empty"),
            ("params file a directory", exe, ["--params-file", str(tmp)], "a directory"),
            ("params file for another node", exe, ["--params-file", str(f["other"])],
             f"no section for node '{exe}'"),
            ("unknown -p", exe, ["-p", "sample_intervall:=60.0"],
             "unknown parameter 'sample_intervall'"),
            ("params_set a directory", exe, ["-p", f"params_set:={tmp}", "-p",
                                             "autostart:=true"] if exe == "energy_manager"
             else ["-p", f"params_set:={tmp}"], "a directory"),
        ]
    out += [
        ("flight_plan_file a directory", "plant_sim", ["-p", f"flight_plan_file:={tmp}"],
         "flight_plan_file="),
        ("resume", "plant_sim", ["-p", "resume:=true"], "resume=true"),
        ("energy_reserve above the usable energy", "energy_manager",
         ["-p", "energy_reserve:=2.0e9", "-p", "autostart:=true"], "usable energy"),
    ]
    return out


def test_bad_start_up_inputs_are_one_line_and_exit_2(tmp_path: Path) -> None:
    """A missing or corrupt --params-file, params_set / flight_plan_file naming a directory, an
    unknown -p parameter, an empty params file and energy_reserve above the usable energy: none
    gives a traceback (rclpy.init is inside the try) or is accepted silently; each is one line
    on stderr naming the input, and exit status 2."""
    cases = _cases(tmp_path)
    procs = []
    for _case, exe, args, _ in cases:   # all at once: each start-up takes a second or two
        procs.append(subprocess.Popen([str(EXECUTABLES[exe]), "--ros-args", *args],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      stdin=subprocess.DEVNULL, text=True))
    try:
        results = [p.communicate(timeout=120) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=5)
    failures = []
    for (case, exe, _, says), p, (_stdout, stderr) in zip(cases, procs, results, strict=True):
        lines = [ln for ln in stderr.splitlines() if ln.strip()]
        last = lines[-1] if lines else ""
        if p.returncode != 2 or "Traceback" in stderr or says not in last \
                or not last.startswith(("EnergyManagerNode: ", "PlantSimNode: ")):
            failures.append(f"{exe} / {case}: exit {p.returncode}, stderr {stderr[-600:]!r}")
    assert not failures, "\n".join(failures)


def test_plant_at_300_s_with_an_energy_manager_at_60_s(ros_context, ros_executor) -> None:
    """The energy manager at delta = 60 s with a plant at 300 s (unchecked, it plans to the end,
    1919 kg, without a warning): it refuses every state (the fingerprint differs), no
    setpoint is applied, and the plant flies its safe default on the timeouts."""
    manager = EnergyManagerNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=60.0), Parameter("autostart", value=True)])
    plant = plant_node.PlantSimNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=300.0), Parameter("start_delay", value=0.0),
        Parameter("setpoint_timeout", value=0.3), Parameter("max_steps", value=2),
        Parameter("republish_period", value=0.1)])
    for node in (manager, plant):
        ros_executor.add_node(node)
    try:
        assert spin_until(ros_executor, lambda: plant.phase is plant_node.Phase.DONE, 60.0)
        assert manager.rejections >= 2 and manager.solves == 0
        assert plant.stats.setpoints_applied == 0 and plant.stats.timeouts == 2
    finally:
        for node in (manager, plant):
            ros_executor.remove_node(node)
            node.destroy_node()


def test_states_carry_their_flight_and_scenario(ros_context, ros_executor) -> None:
    """Each state carries the plant's flight_id (new at every start, so a restarted plant's new
    flight in the same bag is marked) and the scenario's fingerprint; the physical limits and
    excursions are published with it."""
    states: list[AircraftState] = []
    listener = rclpy.create_node("state_listener", context=ros_context)
    listener.create_subscription(AircraftState, interfaces.STATE_TOPIC, states.append,
                                 interfaces.qos("stream"))
    plants = [plant_node.PlantSimNode(context=ros_context, parameter_overrides=[
        Parameter("sample_interval", value=300.0), Parameter("start_delay", value=0.0),
        Parameter("republish_period", value=0.1)]) for _ in range(2)]
    ros_executor.add_node(listener)
    try:
        for plant in plants:
            ros_executor.add_node(plant)
            assert spin_until(ros_executor, lambda p=plant: any(
                s.flight_id == p.flight_id for s in states), 10.0)
            ros_executor.remove_node(plant)
        assert plants[0].flight_id != plants[1].flight_id and 0 not in {p.flight_id
                                                                         for p in plants}
        expected = scenario_fingerprint(load_scenario("paper", sample_interval_s=300.0))
        assert {s.scenario_fingerprint for s in states} == {expected}
        assert all(s.limits == 0 and s.excursions == 0 and s.battery_deficit == 0.0
                   for s in states)
    finally:
        for node in (*plants, listener):
            node.destroy_node()


@pytest.mark.parametrize("attribute", ["limits", "excursions", "limited_steps",
                                       "excursion_steps", "battery_deficit", "flight_id",
                                       "scenario_fingerprint", "demand_shortfall"])
def test_aircraft_state_has_the_reliability_fields(attribute: str) -> None:
    assert hasattr(AircraftState(), attribute)


def test_a_bag_path_that_cannot_be_made_is_one_line_and_exit_2(tmp_path: Path) -> None:
    """The recorder's bag_path under a file: one line and exit status 2, no traceback."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    exe = _executable("hybrid_em_node", "recorder")
    proc = subprocess.run([str(exe), "--ros-args", "-p", f"bag_path:={blocker / 'bag'}"],
                          capture_output=True, text=True, timeout=60, check=False)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert "bag_path=" in lines[0] and "cannot be created" in lines[0], lines[0]
