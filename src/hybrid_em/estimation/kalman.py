"""A Kalman filter on the battery energy and the aircraft mass, with the model's drag and
fuel-map factors estimated beside it.

State and prediction (per step of delta seconds, n systems):

    E_{k+1} = E_k - delta P_b,k            (P_b,k the commanded battery power, applied to
                                            within s_cmd; without a command the reported one,
                                            std s_b)
    m_{k+1} = m_k - n delta phi_k          (phi_k the reported fuel flow, std s_phi)

so the process noise is diag((delta s_cmd)^2 or (delta s_b)^2, (n delta s_phi)^2); a reported
battery power that contradicts the command (HELD_BACK_SIGMAS) is the step's prediction instead.
Measurements: E and m with their sensors' deviations. The two channels are independent, so the
covariance stays diagonal; it is kept as a 2 x 2 matrix all the same. A measurement with zero
deviation is taken as exact (the estimate is the measurement, its variance 0), so with every
deviation 0 the filter passes the measurements through unchanged.

Model factors, each a scalar Kalman filter with a random walk of ``factor_drift_std`` per step:

- drag factor d: the step's reported drive power y against the prediction at the step's
  start-of-step mass estimate, y = a + d b + v (a the drag-free part, b the drag's share,
  :class:`ModelBasis`); var(v) = s_drv^2 + (model_error y)^2 + (disturbance y)^2;
- fuel-map factor f: the reported fuel flow against the nominal map at the reported
  gas-turbine power, phi = f phi_0(P_gt) + v; var(v) = s_phi^2 + (model_error phi)^2
  + (phi_0' s_drv f)^2 (the gas-turbine power's own noise through the map's slope).

Descending steps (DESCENT_SHARE) are not observed for the drag factor; steps with the gas
turbine at its floor carry the fuel map's floor, not its slope, and are skipped for the fuel
factor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..mission import Mission
from .model import ModelBasis

DESCENT_SHARE = 0.05
"""A step whose drag-free drive power (kinetic and potential) is below -DESCENT_SHARE times
its drag power is a descent: its drive power is a small difference of large terms whose
structural errors the drag factor would absorb at a large gain; it is not observed."""


@dataclass(frozen=True)
class EstimatorSettings:
    """What the filter assumes of the sensors and the model; ``enabled`` turns it on."""

    enabled: bool = False
    """Plan from the filter's estimate (True) or from the raw measurement (False)."""
    mass_noise_std_kg: float = 0.0
    """Measured mass: its sensor's standard deviation (kg)."""
    energy_noise_std_mj: float = 0.0
    """Measured battery energy: its sensor's standard deviation (MJ per system)."""
    fuel_rate_noise_std_kg_s: float = 0.0
    """Reported fuel flow (kg/s per system)."""
    drive_power_noise_std_mw: float = 0.0
    """Reported drive and gas-turbine powers (MW per system)."""
    battery_power_noise_std_mw: float = 0.0
    """Reported battery power (MW per system)."""
    command_error_std_mw: float = 0.0003
    """How closely the battery's chemical power follows the commanded one (MW per system):
    the inverter's tracking (0: exactly); a physical limit holding the command back shows in
    the reported battery power (HELD_BACK_SIGMAS), and that step is predicted with it."""
    adapt: bool = True
    """Estimate the drag and fuel-map factors and plan with them."""
    factor_prior_std: float = 0.1
    """Standard deviation of each factor before the first observation (about 1)."""
    factor_drift_std: float = 0.0
    """Random walk of each factor per step."""
    model_error: float = 0.01
    """Relative error of one step's predicted drive power and fuel flow besides the factors
    (the prediction model's structure: the start-of-step mass held, the sampled profile)."""
    disturbance: float = 0.0
    """Relative standard deviation of the power-demand disturbance (adds to the drive power's
    observation noise)."""
    drag_factor_offset: float = 0.0
    """The drag factor planned with is the estimate less this: drag over-predicted costs
    battery energy the propulsor cannot use in the descent (planned there, then left or
    wasted), drag under-predicted costs little; and a persistent power-demand disturbance
    biases the estimate by a few per cent over a flight phase."""
    reserve_sigmas: float = 3.0
    """k: the MPC plans against E_low + k sigma_E (a chance constraint on the true energy)."""
    bound_slack_mw: float = 0.0
    """The battery power's upper bound of the plan's later steps held this much below the
    propulsor's (MW per system; the step decided keeps its own): where the plan spends at the
    bound (a descent), room for energy the estimate reveals later, which would otherwise be
    left at landing."""

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError(f"estimator.enabled={self.enabled!r}: must be true or false")
        if not isinstance(self.adapt, bool):
            raise ValueError(f"estimator.adapt={self.adapt!r}: must be true or false")
        for key in ("mass_noise_std_kg", "energy_noise_std_mj", "fuel_rate_noise_std_kg_s",
                    "drive_power_noise_std_mw", "battery_power_noise_std_mw",
                    "command_error_std_mw", "factor_prior_std", "factor_drift_std",
                    "model_error", "disturbance", "drag_factor_offset", "reserve_sigmas",
                    "bound_slack_mw"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0:
                raise ValueError(f"estimator.{key}={value!r}: must be a finite number >= 0")

    @classmethod
    def matching(cls, plant: object, **kw: object) -> EstimatorSettings:
        """Enabled settings whose sensor deviations are a plant's (PlantSettings)."""
        fields = {key: getattr(plant, key) for key in (
            "mass_noise_std_kg", "energy_noise_std_mj", "fuel_rate_noise_std_kg_s",
            "drive_power_noise_std_mw", "battery_power_noise_std_mw")}
        fields["disturbance"] = getattr(plant, "power_disturbance_std", 0.0)
        fields.update(kw)
        return cls(enabled=True, **fields)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Reported:
    """What the plant reports of the step just flown (per system)."""

    battery_power_mw: float
    fuel_rate_kg_s: float
    drive_power_mw: float
    gas_turbine_power_mw: float


@dataclass(frozen=True)
class Estimate:
    """The filter's estimate at the start of a step."""

    step: int
    mass_kg: float
    energy_mj: float
    mass_std_kg: float
    energy_std_mj: float
    drag_factor: float = 1.0
    drag_factor_std: float = 0.0
    fuel_factor: float = 1.0
    fuel_factor_std: float = 0.0
    covariance: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))
    """Of (E, m): MJ^2, MJ kg, kg^2."""


class StateEstimator:
    """The filter of the module docstring for one mission; reset() starts a new flight."""

    def __init__(self, mission: Mission, settings: EstimatorSettings,
                 basis: ModelBasis | None = None) -> None:
        self.mission = mission
        self.settings = settings
        self.basis = basis or ModelBasis(mission)
        p = mission.program
        self._fuel = tuple(float(np.asarray(c)) for c in (p.fuel_map.c0, p.fuel_map.c1,
                                                          p.fuel_map.c2))
        self._gt_floor = float(p.bounds.fuel_rate_low_kg_s[0]) if p.horizon else 0.0
        self.reset()

    def reset(self) -> None:
        self.estimate: Estimate | None = None
        s = self.settings
        self._d, self._pd = 1.0, s.factor_prior_std ** 2
        self._f, self._pf = 1.0, s.factor_prior_std ** 2

    def update(self, step: int, mass_kg: float, energy_mj: float,
               reported: Reported | None = None,
               commanded_power_mw: float | None = None) -> Estimate:
        """The estimate at ``step`` from its measured mass and energy and, when the last
        estimate was for ``step - 1``, what the plant reports of that step and the battery
        power commanded for it (None: the reported one); otherwise the filter starts again
        from the measurement, keeping its factors."""
        s = self.settings
        r_e, r_m = s.energy_noise_std_mj ** 2, s.mass_noise_std_kg ** 2
        last = self.estimate
        if last is None or reported is None or step != last.step + 1:
            # No prior: the measurement itself.
            self.estimate = self._estimate(step, float(energy_mj), float(mass_kg),
                                           ((r_e, 0.0), (0.0, r_m)))
        else:
            delta = self.mission.delta
            n = self.mission.scenario.aircraft.n_systems
            if s.adapt:
                self._adapt(last, reported)
            if commanded_power_mw is not None and math.isfinite(commanded_power_mw) \
                    and not _held_back(commanded_power_mw, reported, s):
                pb, pb_std = commanded_power_mw, s.command_error_std_mw
            else:
                pb, pb_std = reported.battery_power_mw, s.battery_power_noise_std_mw
            x_e = float(last.energy_mj - delta * pb)
            x_m = float(last.mass_kg - n * delta * reported.fuel_rate_kg_s)
            q_e = (delta * pb_std) ** 2
            q_m = (n * delta * s.fuel_rate_noise_std_kg_s) ** 2
            (c_ee, c_em), (c_me, c_mm) = last.covariance
            if c_em == 0.0 and c_me == 0.0 and r_e > 0.0 and r_m > 0.0:
                # Diagonal, every channel noisy: _correct's products, one channel at a time.
                self.estimate = self._estimate(step, *_correct_diagonal(
                    x_e, x_m, c_ee + q_e, c_mm + q_m, float(energy_mj), float(mass_kg),
                    r_e, r_m))
            else:
                x, cov = _correct(
                    np.array([x_e, x_m]),
                    np.array(last.covariance) + np.diag([q_e, q_m]),
                    np.array([energy_mj, mass_kg], dtype=float), np.diag([r_e, r_m]))
                self.estimate = self._estimate(
                    step, float(x[0]), float(x[1]), ((float(cov[0, 0]), float(cov[0, 1])),
                                                     (float(cov[1, 0]), float(cov[1, 1]))))
        return self.estimate

    def _estimate(self, step: int, energy_mj: float, mass_kg: float,
                  cov: tuple[tuple[float, float], tuple[float, float]]) -> Estimate:
        return Estimate(
            step, mass_kg, energy_mj, math.sqrt(max(cov[1][1], 0.0)),
            math.sqrt(max(cov[0][0], 0.0)), self._d, math.sqrt(self._pd), self._f,
            math.sqrt(self._pf), cov)

    def _adapt(self, last: Estimate, rep: Reported) -> None:
        """One observation of each factor from the step just flown (``last.step``)."""
        s = self.settings
        k = last.step
        drift = s.factor_drift_std ** 2
        self._pd += drift
        self._pf += drift
        b = self.basis.drag_power_mw(k, last.mass_kg)
        a = self.basis.drive_power_mw(k, last.mass_kg, 0.0)
        y = rep.drive_power_mw
        if math.isfinite(y) and b > 0.0 and a >= -DESCENT_SHARE * b:
            scale = abs(a + self._d * b)
            var = s.drive_power_noise_std_mw ** 2 + ((s.model_error + s.disturbance) * scale) ** 2
            self._d, self._pd = _scalar(self._d, self._pd, y - a, b, var)
        c0, c1, c2 = self._fuel
        p = rep.gas_turbine_power_mw
        if c2 > 0.0:
            p = max(p, -c1 / (2.0 * c2))
        phi0 = c0 + (c1 + c2 * p) * p
        slope = c1 + 2.0 * c2 * p
        phi = rep.fuel_rate_kg_s
        if math.isfinite(phi) and phi0 > self._gt_floor * (1.0 + 1e-6):
            var = s.fuel_rate_noise_std_kg_s ** 2 + (s.model_error * phi0 * self._f) ** 2 \
                + (slope * s.drive_power_noise_std_mw * self._f) ** 2
            self._f, self._pf = _scalar(self._f, self._pf, phi, phi0, var)

    def reserve_mj(self, remaining_steps: int = 0) -> float:
        """k sigma_E of the energy at the last decision that can spend it, as the filter will
        know it then (0 before the first estimate): the last estimate's variance carried
        through the ``remaining_steps`` predictions and corrections still to come before that
        decision (:meth:`final_energy_std_mj`; the MPC counts the steps to the last one whose
        battery power is free: in a descent the propulsor leaves the last steps none). The
        reserve is what that decision keeps above E_low, the energy it leaves being final:
        the plan's floor at the end of its horizon."""
        if self.estimate is None:
            return 0.0
        return self.settings.reserve_sigmas * self.final_energy_std_mj(remaining_steps)

    def final_energy_std_mj(self, remaining_steps: int = 0) -> float:
        """The standard deviation of the energy estimate at the last decision that can spend
        energy, ``remaining_steps`` corrections after the last estimate: the energy variance P
        through P <- (P + q) r / (P + q + r) (the energy channel's prediction with the
        command's error q = (delta s_cmd)^2, then its measurement's correction, r = s_E^2)
        ``remaining_steps`` times. It shrinks with the remaining horizon to the filter's
        steady state (the reserve does not hold back at take-off what the measurements to come
        will resolve), and at that decision it is the estimate's own."""
        e = self.estimate
        if e is None:
            return 0.0
        s = self.settings
        p = e.energy_std_mj ** 2
        q = (self.mission.delta * s.command_error_std_mw) ** 2
        r = s.energy_noise_std_mj ** 2
        n = max(int(remaining_steps), 0)
        # The variance's path does not depend on the measurements: flights of one mission and
        # settings ask for the same few (p, n), each computed once.
        key = (p, q, r, n)
        out = _FINAL_STD.get(key)
        if out is None:
            for _ in range(n):
                p += q
                p = p * r / (p + r) if p + r > 0.0 else 0.0
            if len(_FINAL_STD) >= 4096:
                _FINAL_STD.clear()
            out = _FINAL_STD[key] = math.sqrt(p)
        return out


_FINAL_STD: dict[tuple[float, float, float, int], float] = {}
"""final_energy_std_mj by (variance, q, r, steps)."""


HELD_BACK_SIGMAS = 5.0
"""A reported battery power this many of its deviations away from the commanded one (and
beyond the command's own error) says the command was not applied (a physical limit held it
back): the step is predicted with the reported power."""


def _held_back(commanded_mw: float, reported: Reported, s: EstimatorSettings) -> bool:
    """Whether the reported battery power contradicts the commanded one (HELD_BACK_SIGMAS)."""
    y = reported.battery_power_mw
    if not math.isfinite(y):
        return False
    spread = math.hypot(s.battery_power_noise_std_mw, s.command_error_std_mw)
    return abs(y - commanded_mw) > HELD_BACK_SIGMAS * spread + 1e-9


def _scalar(x: float, p: float, y: float, h: float, r: float) -> tuple[float, float]:
    """One scalar Kalman update of x (variance p) by y = h x + v, var(v) = r."""
    s = h * h * p + r
    if s <= 0.0:
        return x, p
    gain = p * h / s
    return x + gain * (y - h * x), (1.0 - gain * h) * p


def _correct_diagonal(x_e: float, x_m: float, c_e: float, c_m: float, z_e: float, z_m: float,
                      r_e: float, r_m: float
                      ) -> tuple[float, float, tuple[tuple[float, float], tuple[float, float]]]:
    """:func:`_correct` of a diagonal covariance (c_e, c_m) with both channels noisy, in
    scalars: the gain c / (c + r) as c (1 / (c + r)) (the inverse, then the product, as the
    matrix form takes it), the state x + g (z - x), the variance (1 - g) c; the channels do
    not mix. Returns (E, m, covariance)."""
    g_e = c_e * (1.0 / (c_e + r_e))
    g_m = c_m * (1.0 / (c_m + r_m))
    return (x_e + g_e * (z_e - x_e), x_m + g_m * (z_m - x_m),
            (((1.0 - g_e) * c_e, 0.0), (0.0, (1.0 - g_m) * c_m)))


def _correct(x: np.ndarray, cov: np.ndarray, z: np.ndarray, r: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """The Kalman correction of a direct measurement z of x (H = I); an exact channel
    (variance 0) is taken as measured."""
    s = cov + r
    exact = np.diag(r) == 0.0
    if not exact.any():
        # Every channel noisy: the same products on the whole (contiguous) arrays.
        gain = cov @ np.linalg.inv(s)
        return x + gain @ (z - x), (np.eye(len(x)) - gain) @ cov
    out_x, out_cov = x.copy(), cov.copy()
    for i in np.flatnonzero(exact):
        out_x[i] = z[i]
        out_cov[i, :] = out_cov[:, i] = 0.0
    free = np.flatnonzero(~exact)
    if free.size:
        idx = np.ix_(free, free)
        gain = cov[idx] @ np.linalg.inv(s[idx])
        out_x[free] = x[free] + gain @ (z[free] - x[free])
        out_cov[idx] = (np.eye(free.size) - gain) @ cov[idx]
    return out_x, out_cov
