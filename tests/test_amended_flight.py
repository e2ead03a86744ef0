"""Amendments flown offline (closed loop, no DDS): for each kind every bound kept, the battery
ending at E_low, the regret against the clairvoyant flight of the amended plan at most 0.1 %;
refusals change nothing; with no amendment the flight is the unamended one."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from hybrid_em.amendments import CruiseAirspeed, CruiseAltitude, Cut, Hold
from hybrid_em.cli import main
from hybrid_em.mission import Mission
from hybrid_em.mpc import MpcSettings, ShrinkingHorizonMPC
from hybrid_em.params import Scenario
from hybrid_em.studies.closed_loop import ClosedLoopResult, fly
from hybrid_em.studies.regret import clairvoyant

TOL_MJ = 1e-6
TABLE_I_PARALLEL_KG = 1556.39
SAMPLE = """\
- {at_s: 900, cruise_airspeed_m_s: 170}
- {at_s: 1200, hold_s: 600}
- {at_s: 1900, cruise_altitude_m: 11000}
- {at_s: 2100, cut_s: 300}
- {at_s: 2160, cut_s: 6000}
"""

KINDS = {
    "hold": Hold(1800.0, 600.0),
    "cruise_altitude": CruiseAltitude(1200.0, 9000.0),
    "cruise_airspeed": CruiseAirspeed(900.0, 170.0),
    "cut": Cut(1500.0, 300.0),
}


@functools.cache
def _unamended() -> ClosedLoopResult:
    return fly(Scenario(), "admm")


def _check_bounds(res: ClosedLoopResult) -> None:
    mission = Mission(res.scenario)
    lo, up = res.scenario.battery.energy_bounds_mj
    pt = res.scenario.powertrain
    energies = [s.energy_mj for s in res.steps] + [res.final_state.energy_mj]
    assert min(energies) >= lo - TOL_MJ and max(energies) <= up + TOL_MJ
    for s in res.steps:
        b = mission.program_at(s.step, s.mass_kg, s.energy_mj).bounds
        assert b.battery_power_low_mw[0] - 1e-9 <= s.battery_power_mw
        assert s.battery_power_mw <= b.battery_power_up_mw[0] + 1e-9
        assert pt.gas_turbine_power_bounds_mw[0] - 1e-9 <= s.gas_turbine_power_mw
        assert s.gas_turbine_power_mw <= pt.gas_turbine_power_bounds_mw[1] + 1e-9
        assert pt.motor_power_bounds_mw[0] - 1e-9 <= s.motor_power_mw
        assert s.motor_power_mw <= pt.motor_power_bounds_mw[1] + 1e-9
    assert res.max_shortfall_mw == 0.0
    assert res.min_energy_margin_mj >= -TOL_MJ and res.min_power_margin_mw >= -1e-9
    assert res.final_state.excursion_steps == 0


@pytest.mark.parametrize("kind", list(KINDS))
def test_each_amendment_kind_flown_in_flight(kind: str) -> None:
    amendment = KINDS[kind]
    res = fly(Scenario(), "admm", amendments=[amendment])
    (rev,) = res.revisions
    assert rev.accepted and rev.revision == 1 and rev.reason == ""
    assert rev.step == round(amendment.at_s / 60.0)
    plan = res.scenario.flight_plan
    assert plan.revision == 1 and rev.mission_length_s == plan.duration_s
    expected_length = {"hold": 4200.0, "cut": 3300.0}.get(kind, 3600.0)
    assert plan.duration_s == expected_length
    assert len(res.steps) == rev.n_steps == round(expected_length / 60.0)
    assert [s.step for s in res.steps] == list(range(rev.n_steps))
    _check_bounds(res)
    e_low = res.scenario.battery.energy_bounds_mj[0]
    assert abs(res.final_state.energy_mj - e_low) <= 1.0
    # The steps before the amendment were flown as in the unamended flight.
    base = _unamended()
    for a, b in zip(res.steps[:rev.step], base.steps[:rev.step], strict=True):
        assert a.time_s == b.time_s and a.drive_power_mw == b.drive_power_mw
    # Against the same MPC on the amended plan known from take-off.
    figures = clairvoyant(res)
    assert abs(figures["regret_pct"]) <= 0.1, figures
    assert res.summary()["plan_revision"] == 1


def test_all_four_in_one_flight_and_the_cli_summary(capsys: pytest.CaptureFixture[str],
                                                    tmp_path: pytest.TempPathFactory) -> None:
    path = tmp_path / "amend.yaml"  # type: ignore[operator]
    path.write_text(SAMPLE)
    out = tmp_path / "flight.json"  # type: ignore[operator]
    assert main(["simulate", "--amend", str(path), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    for line in ("revision 1 from step 15 (900 s): cruise airspeed 170 m/s at 900 s; mission "
                 "3600 s, 60 steps", "revision 2 from step 20 (1200 s): hold 600 s at 1200 s; "
                 "mission 4200 s, 70 steps", "revision 3 from step 32 (1920 s): cruise "
                 "altitude 11000 m at 1900 s", "revision 4 from step 35 (2100 s): cut 300 s of "
                 "cruise at 2100 s; mission 3900 s, 65 steps", "refused at step 36 (2160 s): "
                 "cut 6000 s of cruise at 2160 s: unflyable: cut_s=6000: longer than the "
                 "cruise left after at_s=2160 (140 s, to 2300 s)", "clairvoyant_fuel_kg",
                 "regret_pct"):
        assert line in text, text
    import json

    summary = json.loads(out.read_text())["summary"]
    assert summary["plan_revision"] == 4 and summary["mission_length_s"] == 3900.0
    assert len(summary["revisions"]) == 5 and not summary["revisions"][4]["accepted"]
    assert abs(summary["regret_pct"]) <= 0.1
    assert summary["fuel_burnt_kg"] == pytest.approx(
        summary["clairvoyant_fuel_kg"] * (1 + summary["regret_pct"] / 100), rel=1e-12)


def test_no_amendment_and_a_refused_one_fly_the_table_i_flight() -> None:
    base = _unamended()
    assert round(base.fuel_kg, 2) == TABLE_I_PARALLEL_KG
    assert base.revisions == () and base.scenario.flight_plan.revision == 0
    refused = fly(Scenario(), "admm", amendments=[Cut(1500.0, 900.0)])
    (rev,) = refused.revisions
    assert not rev.accepted and rev.refusal == "unflyable" and rev.revision == 0
    assert "cut_s=900: longer than the cruise left" in rev.reason
    assert refused.scenario == Scenario()
    assert refused.fuel_kg == base.fuel_kg
    assert [s.battery_power_mw for s in refused.steps] == \
        [s.battery_power_mw for s in base.steps]


def test_the_warm_start_is_carried_over_where_the_plan_is_unchanged() -> None:
    """After a cut the ADMM starts from the carried state: its first solve on the new
    mission is warm and its plan ends the flight at E_low like a cold one."""
    from hybrid_em.amendments import apply
    from hybrid_em.retiming import step_correspondence

    scenario = Scenario()
    mission = Mission(scenario)
    mpc = ShrinkingHorizonMPC(mission, MpcSettings())
    plant_state = _unamended().steps[24]
    mpc.step(24, plant_state.mass_kg, plant_state.energy_mj)
    nxt = _unamended().steps[25]
    new_plan = apply(scenario.flight_plan, Cut(1500.0, 300.0), 1500.0, scenario)
    new = Mission(scenario.replace(flight_plan=new_plan))
    old_steps = step_correspondence(mission, new, Cut(1500.0, 300.0))
    mpc.replace_mission(new, old_steps)
    assert mpc.has_warm_state and mpc.n_steps == 55
    warm = mpc.step(25, nxt.mass_kg, nxt.energy_mj)
    cold = ShrinkingHorizonMPC(new, dataclasses.replace(MpcSettings(), warm_start=False)).step(
        25, nxt.mass_kg, nxt.energy_mj)
    assert warm.result.success and cold.result.success
    assert warm.result.horizon == cold.result.horizon == 30
    assert warm.result.fuel_kg == pytest.approx(cold.result.fuel_kg, rel=1e-4)
    e_low = scenario.battery.energy_bounds_mj[0]
    assert warm.result.energy_mj[-1] == pytest.approx(e_low, abs=1e-3)
    with pytest.raises(ValueError, match=r"old_steps: 3 entries, must be one per step"):
        mpc.replace_mission(new, np.zeros(3, dtype=int))


@pytest.mark.parametrize("noisy", [False, True])
def test_the_point_mass_plant_switches_guidance_at_the_step_boundary(noisy: bool) -> None:
    from hybrid_em.amendments import apply
    from hybrid_em.plant import PlantSettings, make_plant
    from hybrid_em.plant.switching import switch_mission

    scenario = Scenario(sample_interval_s=300.0)
    mission = Mission(scenario)
    settings = PlantSettings(physics="point_mass", integration_step_s=5.0,
                             mass_noise_std_kg=1.0 if noisy else 0.0)
    plant = make_plant(mission, settings)
    for _ in range(6):  # to 1800 s, in cruise
        plant.advance(None)
    hold = Mission(scenario.replace(flight_plan=apply(scenario.flight_plan, Hold(1800.0, 600.0),
                                                      1800.0, scenario)))
    switch_mission(plant, hold)
    assert plant.mission is hold and not plant.state.final
    for _ in range(2):  # the hold: level at the cruise altitude and airspeed
        st = plant.advance(None)
        assert abs(st.altitude_m - 12750.0) < 5.0 and abs(st.airspeed_m_s - 190.0) < 0.5
    while not plant.state.final:
        st = plant.advance(None)
    assert st.step == hold.n_steps == 14 and st.time_s == 4200.0
    assert abs(st.altitude_m) < 50.0
    with pytest.raises(ValueError, match=r"sample_interval_s=60.0: must be the plant's"):
        switch_mission(plant, Mission(Scenario()))


def test_a_malformed_amendment_file_is_refused_before_the_flight(
        capsys: pytest.CaptureFixture[str], tmp_path: pytest.TempPathFactory) -> None:
    path = tmp_path / "bad.yaml"  # type: ignore[operator]
    path.write_text("- {at_s: 900, cruise_airspeed_m_s: 170}\n- {at_s: 1200, hold: 600}\n")
    assert main(["simulate", "--amend", str(path)]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml[1]: must hold exactly one of ['hold_s', 'cruise_altitude_m', " \
           "'cruise_airspeed_m_s', 'cut_s'] (has none)" in err, err
