"""The MPC's model with a drag factor and a fuel-map factor.

The drive power of eq. (26) is affine in the drag coefficient C_D (a0, a1, a2 scaled together):
P_drv(m; d) = P_drv(m; 1) + (d - 1) (P_drv(m; 2) - P_drv(m; 1)), coefficient by coefficient,
exactly. The fuel map scaled by f is f (beta0 + beta1 P + beta2 P^2): the same vertex, every
fuel rate (and its bounds) times f. A plant with ``drag_error = d - 1`` and
``fuel_map_error = f - 1`` is the model with factors (d, f).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..aircraft import DrivePowerCoefficients
from ..mission import Mission
from ..powertrain import QuadraticMap
from ..program import _FIELDS, HorizonProgram, MissionTables, next_step_drive

_CACHE = 8
"""Root programs kept per basis (the last few factor pairs asked for)."""


class ModelBasis:
    """The whole-mission programs of a mission for any drag and fuel-map factors."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        parts = _PARTS.get(id(mission))
        if parts is None or parts[0] is not mission:
            parts = _drag_parts(mission)
            if len(_PARTS) >= _CACHE:
                _PARTS.pop(next(iter(_PARTS)))
            _PARTS[id(mission)] = parts
        self.drive = parts[1]
        """The drive-power coefficients at drag factor 1."""
        self.drag_part = parts[2]
        """The drive power's part proportional to the drag factor (at factor 1)."""
        self._roots: dict[tuple[float, float, bool], HorizonProgram] = {}
        # Per step as floats: the filter's one-step predictions in scalar arithmetic (the
        # same operations as DrivePowerCoefficients.power_mw, without an array per call).
        self._one, self._part = parts[3], parts[4]
        self._stack_one, self._stack_part = (np.vstack((
            d.eta2_mw_per_kg2, d.eta1_mw_per_kg, d.eta0_mw, e.eta2_mw_per_kg2, e.eta1_mw_per_kg,
            e.eta0_mw)).astype(float) for d, e in ((c, next_step_drive(c)) for c in (
                self.drive, self.drag_part)))
        self._fuel_maps: dict[float, QuadraticMap] = {}
        self._constants: dict[float, tuple[np.ndarray, float] | None] = {}
        """The root programs' constants (MissionTables.refuelled), by fuel factor."""

    def drive_power_mw(self, step: int, mass_kg: float, drag_factor: float = 1.0) -> float:
        """Predicted drive power of ``step`` at ``mass_kg`` (MW per system)."""
        base = _power(self._one, step, mass_kg)
        return base + (drag_factor - 1.0) * self.drag_power_mw(step, mass_kg)

    def drag_power_mw(self, step: int, mass_kg: float) -> float:
        """d P_drv / d(drag factor) at ``step`` and ``mass_kg``: the drag's share at factor 1."""
        return _power(self._part, step, mass_kg)

    def program(self, drag_factor: float = 1.0, fuel_factor: float = 1.0,
                within_step: bool = False) -> HorizonProgram:
        """The mission's program (k = 0) for the factors; the mission's own at (1, 1).
        ``within_step``: its propulsor bound takes the drive power's minimum over each step
        towards the next step's (``HorizonProgram.step_end_drive``, program.next_step_drive)."""
        key = (float(drag_factor), float(fuel_factor), bool(within_step))
        if key == (1.0, 1.0, False):
            return self.mission.program
        root = self._roots.get(key)
        if root is None:
            base = self.mission.program
            d = key[0] - 1.0
            # Each coefficient at factor 1 plus d times its drag part, the step-end drive's
            # (next_step_drive of the drive: the shift of each term) beside them, in one pass.
            rows = self._stack_one + d * self._stack_part
            drive = DrivePowerCoefficients(rows[0], rows[1], rows[2])
            end = DrivePowerCoefficients(rows[3], rows[4], rows[5]) if within_step else None
            fuel = self._fuel_maps.get(key[1])
            if fuel is None:
                if len(self._fuel_maps) >= _CACHE:
                    self._fuel_maps.pop(next(iter(self._fuel_maps)))
                fm = base.fuel_map
                fuel = self._fuel_maps[key[1]] = QuadraticMap(
                    *(np.asarray(c, dtype=float) * key[1] for c in (fm.c0, fm.c1, fm.c2)))
            # The mission program's fields with the two maps replaced, none of its caches
            # (they depend on the maps); its rules hold for any factor > 0 but the demand
            # check, which every tail makes again from its state.
            root = object.__new__(HorizonProgram)
            root.__dict__.update({name: getattr(base, name) for name in _FIELDS})
            root.__dict__.update(drive=drive, fuel_map=fuel, step_end_drive=end)
            tables = root.__dict__["tables"] = MissionTables(root)
            # The constants depend on the fuel factor alone: shared by its roots.
            if key[1] not in self._constants:
                if len(self._constants) >= _CACHE:
                    self._constants.pop(next(iter(self._constants)))
                self._constants[key[1]] = base.tables.refuelled(root)
            constants = self._constants[key[1]]
            if constants is not None:
                tables.__dict__["constants"] = constants
            if len(self._roots) >= _CACHE:
                self._roots.pop(next(iter(self._roots)))
            self._roots[key] = root
        return root

    def program_at(self, k: int, mass_kg: float, energy_mj: float, drag_factor: float = 1.0,
                   fuel_factor: float = 1.0, within_step: bool = False) -> HorizonProgram:
        """The shrinking-horizon program at step k for the factors (N - k steps)."""
        if not 0 <= k < self.mission.n_steps:
            raise ValueError(f"step={k}: must be in [0, {self.mission.n_steps - 1}]")
        return self.program(drag_factor, fuel_factor, within_step).tail(k, mass_kg, energy_mj)


Rows = tuple[list[float], list[float], list[float]]
Parts = tuple[Mission, DrivePowerCoefficients, DrivePowerCoefficients, Rows, Rows]

_PARTS: dict[int, Parts] = {}
"""The drag parts of the last few missions (by identity; each entry holds its mission, so the
id is not reused while it is kept): a campaign's flights of one mission share them."""


def _drag_parts(mission: Mission) -> Parts:
    """The mission's drive power at drag factor 1 and its part proportional to the factor
    (the drive power at twice the drag coefficients less that at once), and both as rows."""
    s = mission.scenario
    ac = s.aircraft
    doubled = Mission(s.replace(aircraft=dataclasses.replace(
        ac, drag_a0=2.0 * ac.drag_a0, drag_a1_per_deg=2.0 * ac.drag_a1_per_deg,
        drag_a2_per_deg2=2.0 * ac.drag_a2_per_deg2)))
    one, two = mission.drive, doubled.drive
    part = DrivePowerCoefficients(
        two.eta2_mw_per_kg2 - one.eta2_mw_per_kg2, two.eta1_mw_per_kg - one.eta1_mw_per_kg,
        two.eta0_mw - one.eta0_mw)
    return mission, one, part, _rows(one), _rows(part)


def _rows(drive: DrivePowerCoefficients) -> Rows:
    return (np.asarray(drive.eta2_mw_per_kg2, dtype=float).tolist(),
            np.asarray(drive.eta1_mw_per_kg, dtype=float).tolist(),
            np.asarray(drive.eta0_mw, dtype=float).tolist())


def _power(rows: Rows, step: int, mass_kg: float) -> float:
    """(eta2 m + eta1) m + eta0 of one step, as DrivePowerCoefficients.power_mw has it."""
    if not 0 <= step < len(rows[2]):
        raise IndexError(f"step={step}: must be in [0, {len(rows[2]) - 1}]")
    m = float(mass_kg)
    return (rows[0][step] * m + rows[1][step]) * m + rows[2][step]
