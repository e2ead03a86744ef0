"""Model functions against hand-checked values and independent formulations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybrid_em import battery
from hybrid_em.aircraft import angle_of_attack_deg
from hybrid_em.atmosphere import isa_density_kg_m3, troposphere_density_kg_m3
from hybrid_em.mission import Mission
from hybrid_em.params import Scenario
from hybrid_em.powertrain import QuadraticMap
from hybrid_em.program import HorizonProgram

U, R = 1500.0, 0.035


def test_reference_density_at_cruise() -> None:
    # SCENARIO: about 0.2893 kg/m^3 from the tropospheric formula at 12750 m.
    assert float(troposphere_density_kg_m3(12750.0)) == pytest.approx(0.2893, abs=5e-5)
    assert float(isa_density_kg_m3(0.0)) == pytest.approx(1.225, abs=1e-3)
    # Tropopause 0.3639 kg/m^3; the stratosphere decays exponentially above it.
    assert float(isa_density_kg_m3(11000.0)) == pytest.approx(0.3639, abs=1e-3)
    assert float(isa_density_kg_m3(12750.0)) < float(troposphere_density_kg_m3(12750.0))


def test_battery_map_hand_value_and_round_trip() -> None:
    # By hand: U^2/R = 64.2857 MW; g(1) = 32.1429 (1 - sqrt(1 - 4/64.2857)) = 1.01606 MW.
    assert float(battery.chemical_power_mw(1.0, U, R)) == pytest.approx(1.01606, abs=1e-5)
    pc = np.linspace(-5.0, battery.max_output_power_mw(U, R), 201)
    pb = battery.chemical_power_mw(pc, U, R)
    np.testing.assert_allclose(battery.output_power_mw(pb, U, R), pc, rtol=0, atol=1e-9)
    # At the peak of the output power the chemical power is U^2/2R.
    assert float(pb[-1]) == pytest.approx(battery.max_chemical_power_mw(U, R), rel=1e-9)
    with pytest.raises(ValueError, match="exceeds U\\^2/4R"):
        battery.chemical_power_mw(20.0, U, R)


def test_battery_map_is_convex_and_increasing() -> None:
    pc = np.linspace(-3.0, 15.0, 400)
    pb = battery.chemical_power_mw(pc, U, R)
    assert np.all(np.diff(pb) > 0)
    assert np.all(np.diff(pb, 2) > -1e-12)


def test_quadratic_map_inverse_and_monotone_extension() -> None:
    q = QuadraticMap(0.1, 0.9, 0.02)
    x = np.linspace(-20.0, 10.0, 61)
    y = q(x)
    right = x >= q.vertex()
    np.testing.assert_allclose(q.inverse(y[right]), x[right], atol=1e-9)
    value, d1, d2 = q.monotone(x)
    assert np.all(np.diff(value) >= -1e-12)
    assert np.all(d1 >= -1e-12)
    np.testing.assert_allclose(value[~right], q(q.vertex()))
    lin = QuadraticMap(0.08, 1.0, 0.0)
    assert lin.vertex() == -np.inf
    np.testing.assert_allclose(lin.inverse(lin(x)), x)


def test_drive_power_coefficients_at_cruise_by_hand() -> None:
    m = Mission(Scenario())
    i = 25  # t = 1500 s: level cruise at 190 m/s
    assert m.profile.time_s[i] == 1500.0
    assert m.profile.airspeed_m_s[i] == pytest.approx(190.0)
    assert m.profile.flight_path_angle_rad[i] == pytest.approx(0.0, abs=1e-12)
    # By hand with rho = 0.289278, S = 77.3, a2 = 5.3e-4, b0 = 0.43, b1 = 0.11, a1 = 0.004,
    # a0 = 0.029, g = 9.81, per system (n = 4) in MW:
    assert m.drive.eta2_mw_per_kg2[i] == pytest.approx(4.9608e-10, rel=1e-4)
    assert m.drive.eta1_mw_per_kg[i] == pytest.approx(-6.0848e-7, rel=1e-3)
    assert m.drive.eta0_mw[i] == pytest.approx(0.41148, rel=1e-4)
    assert float(m.drive.power_mw(41000.0)[i]) == pytest.approx(1.2204, abs=1e-3)


def test_drive_power_at_take_off_matches_direct_evaluation() -> None:
    """Eq. (26) equals eq. (12) with alpha taken from the lift balance (11), T sin(a) = 0."""
    sc = Scenario()
    m = Mission(sc)
    ac = sc.aircraft
    prof = m.profile
    mass = ac.initial_mass_kg
    rho = float(troposphere_density_kg_m3(12750.0))
    v = prof.airspeed_m_s[0]
    gam = prof.flight_path_angle_rad[0]
    alpha = float(angle_of_attack_deg(ac, sc.options, prof, mass)[0])
    lift_needed = mass * (v * prof.flight_path_angle_rate_rad_s[0]
                          + ac.gravity_m_s2 * math.cos(gam))
    c_l = ac.lift_b0 + ac.lift_b1_per_deg * alpha
    assert 0.5 * c_l * rho * ac.wing_area_m2 * v**2 == pytest.approx(lift_needed, rel=1e-12)
    c_d = ac.drag_a0 + ac.drag_a1_per_deg * alpha + ac.drag_a2_per_deg2 * alpha**2
    direct_w = (0.5 * mass * prof.airspeed_sq_rate_m2_s3[0]
                + mass * ac.gravity_m_s2 * math.sin(gam) * v
                + 0.5 * c_d * rho * ac.wing_area_m2 * v**3)
    per_system_mw = direct_w / ac.n_systems / 1e6
    assert float(m.drive.power_mw(mass)[0]) == pytest.approx(per_system_mw, rel=1e-10)
    # About 3.53 MW per system at take-off (climb at 131.9 m/s).
    assert per_system_mw == pytest.approx(3.532, abs=2e-3)


def test_kinetic_term_forms_differ_only_in_the_kinetic_term() -> None:
    base = Scenario()
    paper = Mission(base).drive
    code = Mission(base.replace(options=base.options.__class__(kinetic_term="v_delta_v"))).drive
    np.testing.assert_allclose(paper.eta2_mw_per_kg2, code.eta2_mw_per_kg2)
    np.testing.assert_allclose(paper.eta0_mw, code.eta0_mw)
    assert not np.allclose(paper.eta1_mw_per_kg, code.eta1_mw_per_kg)


def test_horizon_grids() -> None:
    assert Mission(Scenario()).n_steps == 60
    code = Scenario().replace(options=Scenario().options.__class__(horizon_grid="code"))
    assert Mission(code).n_steps == 61
    assert Mission(Scenario(sample_interval_s=10.0)).n_steps == 360


def test_authors_code_cruise_angle_of_attack() -> None:
    from hybrid_em.params import load_scenario

    for name, expected in (("authors-code", 2.1), ("paper", 5.4)):
        sc = load_scenario(name)
        m = Mission(sc)
        alpha = angle_of_attack_deg(sc.aircraft, sc.options, m.profile, 41000.0)[25]
        assert alpha == pytest.approx(expected, abs=0.35)


@pytest.mark.parametrize("architecture", ["parallel", "series"])
def test_tail_equals_a_fully_validated_program(architecture: str) -> None:
    """The shrinking-horizon program re-checks only the state's rules; it is field for field
    the program a full validation builds, and a bad state is still refused."""
    import dataclasses

    from hybrid_em.program import HorizonProgram, ProgramError

    program = Mission(_paper(architecture)).program
    for k in (0, 1, 17, program.horizon - 1):
        tail = program.tail(k, 40_000.0 - k, 1000.0)
        full = HorizonProgram(**{f.name: getattr(tail, f.name)
                                 for f in dataclasses.fields(HorizonProgram)})
        for f in dataclasses.fields(HorizonProgram):
            a, b = getattr(tail, f.name), getattr(full, f.name)
            if dataclasses.is_dataclass(a):
                for g in dataclasses.fields(a):
                    assert np.array_equal(getattr(a, g.name), getattr(b, g.name)), f.name
            else:
                assert a == b, f.name
        assert np.array_equal(tail.bounds.battery_power_up_mw, full.bounds.battery_power_up_mw)
    for mass, energy, words in ((float("nan"), 1000.0, "initial_mass_kg"),
                                (-1.0, 1000.0, "initial_mass_kg"),
                                (40_000.0, -5.0, "initial_energy_mj"),
                                (4e6, 1000.0, "exceeds what the gas turbine")):
        with pytest.raises(ProgramError, match=words):
            program.tail(3, mass, energy)
    with pytest.raises(ProgramError, match="step=60"):
        program.tail(program.horizon, 40_000.0, 1000.0)


def _paper(architecture: str) -> Scenario:
    from hybrid_em.params import load_scenario

    return load_scenario("paper", architecture=architecture)


def test_a_one_step_window_has_the_steps_own_bounds() -> None:
    """tail(k, ..., stop=k + 1), what the plant checks its excursions against every step, has
    the first-step bounds of the whole tail (each step's bounds are its own)."""
    import dataclasses

    for architecture in ("parallel", "series"):
        s = _paper(architecture)
        s = s.replace(options=dataclasses.replace(s.options, windmilling=True))
        program = Mission(s).program
        for k in range(program.horizon):
            whole = program.tail(k, 40_000.0, 400.0).bounds
            window = program.tail(k, 40_000.0, 400.0, stop=k + 1)
            assert window.horizon == 1
            assert window.bounds.battery_power_low_mw[0] == whole.battery_power_low_mw[0]
            assert window.bounds.battery_power_up_mw[0] == whole.battery_power_up_mw[0]


def _fields_equal(a: object, b: object) -> bool:
    """Field for field (nested dataclasses, arrays bit for bit with their dtype)."""
    import dataclasses

    if dataclasses.is_dataclass(a):
        return type(a) is type(b) and all(
            _fields_equal(getattr(a, f.name), getattr(b, f.name))
            for f in dataclasses.fields(a))  # type: ignore[arg-type]
    x, y = np.asarray(a), np.asarray(b)
    return x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)


def test_compiled_tail_is_the_numpy_program_on_many_states() -> None:
    """tail's compiled state-dependent part (program_kernel.state_bounds) gives the very numbers
    of the NumPy code: for random steps, windows and states, both architectures, windmilling and
    the motor-rating bound, the prior drive power and every bound equal bit for bit those of a
    fully validated program (dataclasses.replace runs __init__), and so do tails of tails; a
    refused state is refused with the same message."""
    import dataclasses

    from hybrid_em.program import ProgramError

    def numpy_tail(p: HorizonProgram, k: int, mass: float, energy: float,
                   stop: int | None) -> HorizonProgram:
        m = p.motor_map
        motor = QuadraticMap(*(np.asarray(c)[k:stop] for c in (m.c0, m.c1, m.c2)))
        return dataclasses.replace(p, drive=p.drive[k:stop], motor_map=motor,
                                   step_end_drive=None if p.step_end_drive is None
                                   else p.step_end_drive[k:stop],
                                   initial_mass_kg=mass, initial_energy_mj=energy,
                                   step_offset=p.step_offset + k)

    rng = np.random.default_rng(7)
    checked = refused = 0
    for architecture in ("parallel", "series"):
        for options in ({}, {"windmilling": True}, {"battery_upper_bound": "motor_rating"}):
            for delta in (60.0, 10.0):
                s = _paper(architecture).replace(sample_interval_s=delta)
                s = s.replace(options=dataclasses.replace(s.options, **options))
                program = Mission(s).program
                for _ in range(25):
                    k = int(rng.integers(0, program.horizon))
                    stop = None if rng.random() < 0.7 else int(rng.integers(k + 1,
                                                                            program.horizon + 1))
                    mass = float(rng.choice([rng.uniform(30_000, 45_000), 3e6]))
                    energy = float(rng.uniform(0.0, 2000.0))
                    try:
                        fast: HorizonProgram | str = program.tail(k, mass, energy, stop)
                    except ProgramError as exc:
                        fast = str(exc)
                    try:
                        slow: HorizonProgram | str = numpy_tail(program, k, mass, energy, stop)
                    except ProgramError as exc:
                        slow = str(exc)
                    if isinstance(slow, str):
                        assert fast == slow
                        refused += 1
                        continue
                    assert isinstance(fast, HorizonProgram), fast
                    assert _fields_equal(fast, slow) and fast.step_offset == slow.step_offset
                    assert _fields_equal(fast.bounds, slow.bounds)
                    assert _fields_equal(fast.prior_drive_power_mw, slow.prior_drive_power_mw)
                    if fast.horizon > 3:
                        again = fast.tail(2, mass - 25.0, energy, None)
                        want = numpy_tail(slow, 2, mass - 25.0, energy, None)
                        assert _fields_equal(again, want) and _fields_equal(again.bounds,
                                                                            want.bounds)
                        assert again.origin is not None and again.origin[0] is program
                    checked += 1
    assert checked > 120 and refused > 10


def test_an_empty_window_is_refused() -> None:
    from hybrid_em.program import ProgramError

    program = Mission(_paper("parallel")).program
    with pytest.raises(ProgramError, match="stop=3"):
        program.tail(5, 40_000.0, 1000.0, stop=3)
