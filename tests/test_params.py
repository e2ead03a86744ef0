"""The YAML parameter sets: both load, match their sources, and bad values name their key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from hybrid_em.atmosphere import troposphere_density_kg_m3
from hybrid_em.mission import Mission
from hybrid_em.params import (
    ConfigError,
    FlightPlan,
    Scenario,
    config_dir,
    load_flight_plan,
    load_scenario,
)

PAPER_YAML = config_dir() / "params_paper.yaml"


def test_paper_set_is_table_one() -> None:
    """The dataclass defaults are Table I; the YAML must say exactly the same."""
    assert load_scenario("paper") == Scenario()


def test_authors_code_set_differs_where_the_code_does() -> None:
    s = load_scenario("authors-code")
    assert s.name == "authors-code"
    ac = s.aircraft
    assert (ac.lift_b0, ac.lift_b1_per_deg) == (0.11, 0.43)
    assert (ac.drag_a0, ac.drag_a1_per_deg, ac.drag_a2_per_deg2) == (0.0282, 0.0042, 5.3613e-4)
    pt = s.powertrain
    assert (pt.motor_kappa0_mw, pt.motor_kappa1, pt.motor_kappa2_per_mw) == (0.0, 1.0, 0.0)
    assert s.options.kinetic_term == "v_delta_v"
    assert s.options.atmosphere == "cruise_reference"
    assert s.options.horizon_grid == "paper"
    # Everything else is Table I.
    paper = load_scenario("paper")
    assert s.battery == paper.battery
    assert s.flight_plan == paper.flight_plan
    assert s.sample_interval_s == paper.sample_interval_s


def test_flight_plan_yaml_is_fig4() -> None:
    assert load_flight_plan(config_dir() / "flight_plan.yaml") == FlightPlan()


@pytest.mark.parametrize(("name", "alpha_deg"), [("paper", 5.4), ("authors-code", 2.1)])
def test_cruise_angle_of_attack_matches_scenario(name: str, alpha_deg: float) -> None:
    """SCENARIO.md: cruise needs about 5.4 deg with Table I and 2.1 deg with the code's set."""
    mission = Mission(load_scenario(name))
    t = mission.profile.time_s
    cruise = (t >= 1100) & (t <= 1900)
    alpha = mission.angle_of_attack_deg(np.full(mission.n_steps, 42000.0))[cruise]
    assert np.all(np.abs(alpha - alpha_deg) < 0.1)


def test_reference_density() -> None:
    assert float(troposphere_density_kg_m3(12750.0)) == pytest.approx(0.2893, abs=1e-4)


def test_overrides_apply() -> None:
    s = load_scenario("authors-code", architecture="series", sample_interval_s=30.0)
    assert (s.architecture, s.sample_interval_s) == ("series", 30.0)


# ------------------------------------------------------------------------- bad values


def _write_variant(tmp_path: Path, section: str | None, key: str, value: object) -> Path:
    data = yaml.safe_load(PAPER_YAML.read_text(encoding="utf-8"))
    (data if section is None else data[section])[key] = value
    path = tmp_path / "variant.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


@pytest.mark.parametrize(("section", "key", "value", "named", "rule"), [
    ("aircraft", "initial_mass_kg", -42000.0, "aircraft.initial_mass_kg", "> 0"),
    ("aircraft", "wing_span_m", 26.2, "aircraft.wing_span_m", "unknown key"),
    (None, "colour", "blue", "colour", "unknown key"),
    ("battery", "mass_kg", "heavy", "battery.mass_kg", "must be a number"),
    ("aircraft", "n_systems", 4.5, "aircraft.n_systems", "integer"),
    ("aircraft", "lift_b1_per_deg", 0.0, "aircraft.lift_b1_per_deg", "> 0"),
    ("aircraft", "lift_b1_per_deg", -0.11, "aircraft.lift_b1_per_deg", "> 0"),
    ("battery", "soc_bounds", [0.85, 0.2], "battery.soc_bounds", "lower bound"),
    ("battery", "soc_bounds", [0.2], "battery.soc_bounds", "2 elements"),
    ("options", "kinetic_term", "full", "options.kinetic_term", "must be one of"),
    (None, "architecture", "tandem", "architecture", "must be one of"),
    ("powertrain", "gas_turbine_power_bounds_mw", [5.0, 0.0],
     "powertrain.gas_turbine_power_bounds_mw", "lower bound"),
    ("options", "windmilling", "yes", "options.windmilling", "true or false"),
])
def test_bad_value_names_its_key(tmp_path: Path, section: str | None, key: str, value: object,
                                 named: str, rule: str) -> None:
    path = _write_variant(tmp_path, section, key, value)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    message = str(info.value)
    assert named in message
    assert rule in message
    assert "\n" not in message


def test_nan_is_rejected(tmp_path: Path) -> None:
    path = _write_variant(tmp_path, "aircraft", "drag_a0", float("nan"))
    with pytest.raises(ConfigError, match=r"aircraft\.drag_a0.*finite"):
        load_scenario(path)


def test_missing_file_and_broken_yaml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        load_scenario(tmp_path / "absent.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("aircraft: [unclosed\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_scenario(broken)
