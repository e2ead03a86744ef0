"""Flight-plan amendments (ROS-free): parsing, the amended plans, refusals, plan identity and
the re-timing of a warm start onto the new steps."""

from __future__ import annotations

import numpy as np
import pytest

from hybrid_em.amendments import (
    AmendmentRefused,
    CruiseAirspeed,
    CruiseAltitude,
    Cut,
    Hold,
    amendment_of,
    apply,
    load_amendments,
    parse_amendments,
)
from hybrid_em.mission import Mission
from hybrid_em.params import ConfigError, FlightPlan, PlanChange, Scenario
from hybrid_em.plant.consistency import MissionIdentity, scenario_fingerprint
from hybrid_em.retiming import carry_state, step_correspondence
from hybrid_em.solvers.admm import AdmmState
from hybrid_em.solvers.admm.layout import CERT_WEIGHTS, STATE_ROWS

PLAN = FlightPlan()
SCENARIO = Scenario()


def test_plan_identity_is_part_of_the_fingerprint() -> None:
    assert PLAN.plan_id == "reference" and PLAN.revision == 0
    mission = Mission(SCENARIO)
    assert (mission.plan_id, mission.plan_revision) == ("reference", 0)
    assert mission.flight_profile.revision == 0
    newer = SCENARIO.replace(flight_plan=apply(PLAN, Hold(1800.0, 600.0), 0.0))
    other = SCENARIO.replace(flight_plan=FlightPlan(plan_id="other"))
    fingerprints = {scenario_fingerprint(s) for s in (SCENARIO, newer, other)}
    assert len(fingerprints) == 3
    assert newer.flight_plan.revision == 1
    assert newer.flight_plan.changes == (PlanChange("hold", 1800.0, 600.0),)
    with pytest.raises(ValueError, match=r"flight_plan.changes.kind='wait': must be one of"):
        PlanChange("wait", 10.0, 5.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"flight_plan.changes.rate=0.0: must be "):
        PlanChange("cruise_altitude", 10.0, 5.0)
    with pytest.raises(ValueError, match=r"flight_plan.speed_waypoints=\[0.0, 3600.0\]: "
                                         r"must cover \[0, duration_s\] as filed"):
        FlightPlan(duration_s=4000.0, changes=(PlanChange("cut", 1500.0, 300.0),))
    with pytest.raises(ValueError, match=r"flight_plan.plan_id=''"):
        FlightPlan(plan_id="")


def test_a_setpoint_planned_on_an_older_revision_is_refused() -> None:
    amended = Mission(SCENARIO.replace(flight_plan=apply(PLAN, Hold(1800.0, 600.0), 0.0)))
    plant = MissionIdentity.of(amended)
    assert plant.plan_revision == 1
    old = MissionIdentity.of(Mission(SCENARIO))
    why = plant.setpoint_mismatch(old.architecture, old.sample_interval_s, old.fingerprint,
                                  old.plan_id, old.plan_revision)
    assert why is not None and why.startswith("plan_revision=0: must be 1")
    assert "older revision" in why
    # Without the revision fields the fingerprint still tells the revisions apart.
    why = plant.setpoint_mismatch(old.architecture, old.sample_interval_s, old.fingerprint)
    assert why is not None and why.startswith("scenario_fingerprint=")
    assert plant.setpoint_mismatch(plant.architecture, plant.sample_interval_s,
                                   plant.fingerprint, "reference", 1) is None
    assert plant.state_mismatch(0, plan_id="elsewhere").startswith("plan_id='elsewhere'")
    assert plant.state_mismatch(0, plan_revision=1) is None


def test_parse_the_four_kinds() -> None:
    items = parse_amendments([{"at_s": 1800, "hold_s": 600}, {"at_s": 1200,
                              "cruise_altitude_m": 9000}, {"at_s": 900,
                              "cruise_airspeed_m_s": 170}, {"at_s": 1500, "cut_s": 300},
                              {"at_s": 1300, "cruise_altitude_m": 11000,
                               "vertical_rate_m_s": 5}])
    assert items == (Hold(1800.0, 600.0), CruiseAltitude(1200.0, 9000.0),
                     CruiseAirspeed(900.0, 170.0), Cut(1500.0, 300.0),
                     CruiseAltitude(1300.0, 11000.0, 5.0))


@pytest.mark.parametrize(("items", "message"), [
    ({"at_s": 1}, r"amendments: must be a list"),
    ([{"hold_s": 600}], r"amendments\[0\].at_s: missing"),
    ([{"at_s": 10, "hold_s": 600, "cut_s": 5}], r"amendments\[0\]: must hold exactly one of"),
    ([{"at_s": 10}], r"amendments\[0\]: must hold exactly one of .* \(has none\)"),
    ([{"at_s": 10, "hold_s": 60}, {"at_s": 10, "hold_s": -6}],
     r"amendments\[1\].hold_s=-6.0: must be a finite number > 0"),
    ([{"at_s": -1, "cut_s": 60}], r"amendments\[0\].at_s=-1.0: must be a finite number >= 0"),
    ([{"at_s": 10, "cut_s": "long"}], r"amendments\[0\].cut_s='long': must be a number"),
    ([{"at_s": 10, "cut_s": 60, "vertical_rate_m_s": 3}],
     r"amendments\[0\].vertical_rate_m_s: unknown field for Cut"),
    (["hold"], r"amendments\[0\]='hold': must be a mapping"),
])
def test_parse_errors_name_the_item_field_and_rule(items: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_amendments(items)


def test_load_a_yaml_file(tmp_path: pytest.TempPathFactory) -> None:
    path = tmp_path / "amend.yaml"  # type: ignore[operator]
    path.write_text("- {at_s: 1800, hold_s: 600}\n- {at_s: 1500, cut_s: 300}\n")
    assert load_amendments(path) == (Hold(1800.0, 600.0), Cut(1500.0, 300.0))


def _samples(plan: FlightPlan, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from hybrid_em.profile import FlightProfile

    p = FlightProfile(plan)
    return p.airspeed_m_s(t), p.altitude_m(t)


def test_hold_levels_off_and_delays_the_rest() -> None:
    new = apply(PLAN, Hold(1800.0, 600.0), 1800.0, SCENARIO)
    assert (new.plan_id, new.revision, new.duration_s) == ("reference", 1, 4200.0)
    before = np.linspace(0.0, 1800.0, 181)
    np.testing.assert_array_equal(np.stack(_samples(new, before)),
                                  np.stack(_samples(PLAN, before)))
    v, h = _samples(new, np.linspace(1800.0, 2400.0, 61))
    np.testing.assert_allclose(v, 190.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(h, 12750.0, rtol=0, atol=1e-9)
    after = np.linspace(1800.0, 3600.0, 181)
    np.testing.assert_allclose(np.stack(_samples(new, after + 600.0)),
                               np.stack(_samples(PLAN, after)), rtol=1e-12, atol=1e-9)
    # The re-timing: steps before the hold are the old ones, then 10 new, then the old shifted.
    old_steps = step_correspondence(Mission(SCENARIO), Mission(SCENARIO.replace(
        flight_plan=new)), Hold(1800.0, 600.0))
    assert len(old_steps) == 70
    np.testing.assert_array_equal(old_steps[:30], np.arange(30))
    np.testing.assert_array_equal(old_steps[30:40], -1)
    np.testing.assert_array_equal(old_steps[40:], np.arange(30, 60))


def test_cut_shortens_the_cruise() -> None:
    new = apply(PLAN, Cut(1500.0, 300.0), 1500.0, SCENARIO)
    assert (new.revision, new.duration_s) == (1, 3300.0)
    t = np.linspace(1500.0, 3300.0, 181)
    np.testing.assert_allclose(np.stack(_samples(new, t)), np.stack(_samples(PLAN, t + 300.0)),
                               rtol=1e-12, atol=1e-9)
    old_steps = step_correspondence(Mission(SCENARIO), Mission(SCENARIO.replace(
        flight_plan=new)), Cut(1500.0, 300.0))
    np.testing.assert_array_equal(old_steps, np.r_[np.arange(25), np.arange(30, 60)])


def test_cruise_altitude_and_airspeed_changes() -> None:
    alt = apply(PLAN, CruiseAltitude(1200.0, 9000.0), 1200.0, SCENARIO)
    assert (alt.revision, alt.duration_s) == (1, 3600.0)
    assert alt.speed_waypoints == PLAN.speed_waypoints
    _, h = _samples(alt, np.array([1200.0, 1575.0, 2000.0, 3600.0]))
    np.testing.assert_allclose(h, [12750.0, 9000.0, 9000.0, 0.0], atol=1e-9)
    spd = apply(PLAN, CruiseAirspeed(900.0, 170.0), 900.0, SCENARIO)
    assert spd.altitude_waypoints == PLAN.altitude_waypoints
    v, _ = _samples(spd, np.array([900.0, 980.0, 1500.0, 2000.0, 3600.0]))
    np.testing.assert_allclose(v, [190.0, 170.0, 170.0, 170.0, 131.9263], atol=1e-9)
    old_steps = step_correspondence(Mission(SCENARIO), Mission(SCENARIO.replace(
        flight_plan=spd)), CruiseAirspeed(900.0, 170.0))
    np.testing.assert_array_equal(old_steps[:15], np.arange(15))
    assert np.all(old_steps[15:34] == -1)
    # Amended twice: the revisions count up, the id stays; each change gives its amendment back.
    both = apply(alt, CruiseAirspeed(1500.0, 180.0), 1300.0, SCENARIO)
    assert (both.plan_id, both.revision) == ("reference", 2)
    assert [amendment_of(c) for c in both.changes] == [CruiseAltitude(1200.0, 9000.0),
                                                       CruiseAirspeed(1500.0, 180.0)]
    assert amendment_of(PlanChange("cut", 5.0, 6.0)) == Cut(5.0, 6.0)
    assert amendment_of(PlanChange("hold", 5.0, 6.0)) == Hold(5.0, 6.0)


@pytest.mark.parametrize(("amendment", "now_s", "kind", "message"), [
    (Hold(600.0, 300.0), 900.0, "past", r"at_s=600: in the past \(the flight is at 900 s\)"),
    (Cut(3700.0, 60.0), 0.0, "malformed", r"at_s=3700: at or after the end of the flight"),
    (CruiseAltitude(300.0, 9000.0), 0.0, "malformed", r"at_s=300: the altitude changes"),
    (CruiseAltitude(1200.0, 12750.0), 0.0, "malformed", r"already the cruise altitude"),
    (Cut(700.0, 60.0), 0.0, "malformed", r"at_s=700: not in cruise"),
    (Cut(1500.0, 600.0), 0.0, "unflyable",
     r"cut_s=600: longer than the cruise left after at_s=1500 \(500 s, to 2000 s\)"),
    (CruiseAltitude(1800.0, 9000.0), 0.0, "unflyable",
     r"takes 375 s, beyond the end of the level altitude at 2000 s"),
    (CruiseAltitude(1200.0, 30000.0, vertical_rate_m_s=60.0), 0.0, "unflyable",
     r"drive_power\[\d+\]=.*exceeds what the gas turbine and motor can deliver"),
    (CruiseAirspeed(1200.0, 500.0, acceleration_m_s2=2.0), 0.0, "unflyable",
     r"drive_power\[\d+\]=.*exceeds what the gas turbine and motor can deliver"),
    (CruiseAirspeed(1200.0, 70.0), 0.0, "unflyable",
     r"angle of attack 14.03 deg at step 24 \(1440 s\) even at the dry mass, above the "
     r"aircraft's range \[-3.9, 10\] deg"),
])
def test_refusals_give_the_reason_and_change_nothing(amendment: object, now_s: float,
                                                    kind: str, message: str) -> None:
    before = FlightPlan()
    with pytest.raises(AmendmentRefused, match=message) as info:
        apply(PLAN, amendment, now_s, SCENARIO)  # type: ignore[arg-type]
    assert info.value.kind == kind
    assert before == PLAN


def test_carry_state_shifts_unchanged_columns_and_reinitialises_changed_ones() -> None:
    at, old_n = 28, 32   # solved at step 28 of a 60-step mission
    data = np.arange(STATE_ROWS * old_n, dtype=float).reshape(STATE_ROWS, old_n)
    state = AdmmState(data, np.ones(5))
    old_steps = np.r_[np.arange(30), np.full(10, -1), np.arange(30, 60)]  # a hold at step 30
    new = carry_state(state, at, old_steps)
    assert new.data.shape == (STATE_ROWS, 70 - at)
    np.testing.assert_array_equal(new.data[:CERT_WEIGHTS, :2], data[:CERT_WEIGHTS, :2])
    np.testing.assert_array_equal(new.data[:CERT_WEIGHTS, 12:], data[:CERT_WEIGHTS, 2:])
    np.testing.assert_array_equal(new.data[:7, 2:12], data[:7, 2:12])
    np.testing.assert_array_equal(new.data[7:CERT_WEIGHTS, 2:12], 0.0)
    assert np.all(np.isnan(new.data[CERT_WEIGHTS]))
    np.testing.assert_array_equal(new.sigma, state.sigma)


def test_an_amended_plan_loads_from_yaml(tmp_path: pytest.TempPathFactory) -> None:
    """A plan file can hold the changes since filing: the same plan (and fingerprint) as the
    one the amendment made."""
    from hybrid_em.params import load_flight_plan

    path = tmp_path / "plan.yaml"  # type: ignore[operator]
    path.write_text("flight_plan:\n  duration_s: 4200.0\n  changes:\n"
                    "    - {kind: hold, start_s: 1800.0, value: 600.0}\n")
    loaded = load_flight_plan(path)
    assert loaded == apply(PLAN, Hold(1800.0, 600.0), 0.0)
    assert (loaded.plan_id, loaded.revision, loaded.filed_duration_s) == ("reference", 1, 3600.0)
    path.write_text("flight_plan:\n  changes:\n    - {kind: cut, start_s: 1500.0, value: 0}\n")
    with pytest.raises(ConfigError, match=r"flight_plan.changes.value=0.0: must be"):
        load_flight_plan(path)
