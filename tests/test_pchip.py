"""Our PCHIP against SciPy's PchipInterpolator (the reference it replaces in the nodes' start-up):
values and derivatives inside and beyond the data, on the flight plan and on random data with
flat, rising, falling and sign-changing runs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from hybrid_em.params import load_scenario
from hybrid_em.pchip import Pchip


def _cases() -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(7)
    plan = load_scenario("paper").flight_plan
    out = [tuple(np.array(v) for v in zip(*plan.speed_waypoints, strict=True)),
           tuple(np.array(v) for v in zip(*plan.altitude_waypoints, strict=True)),
           (np.array([0.0, 1.0]), np.array([2.0, -3.0]))]
    for n in (3, 4, 7, 20):
        for _ in range(10):
            x = np.cumsum(rng.uniform(0.1, 3.0, n))
            y = rng.choice([0.0, 1.0, 2.0, -1.0], n) * rng.uniform(0.5, 2.0) \
                if rng.random() < 0.3 else rng.normal(size=n)
            out.append((x, y))
    return out  # type: ignore[return-value]


@pytest.mark.parametrize(("x", "y"), _cases())
def test_same_curve_and_derivatives_as_scipy(x: np.ndarray, y: np.ndarray) -> None:
    ours, ref = Pchip(x, y), PchipInterpolator(x, y, extrapolate=True)
    span = x[-1] - x[0]
    t = np.concatenate([np.linspace(x[0] - 0.2 * span, x[-1] + 0.2 * span, 401), x])
    for nu in range(4):
        a, b = ours.derivative(nu)(t), ref.derivative(nu)(t)
        scale = max(1.0, float(np.max(np.abs(b))))
        assert np.max(np.abs(a - b)) <= 1e-12 * scale, nu
    assert np.all(ours.derivative(4)(t) == 0.0)


def test_bad_points_are_refused() -> None:
    with pytest.raises(ValueError, match="strictly increasing"):
        Pchip(np.array([0.0, 0.0, 1.0]), np.array([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="length >= 2"):
        Pchip(np.array([0.0]), np.array([1.0]))
