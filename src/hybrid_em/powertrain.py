"""Loss maps of the gas turbine (20), motor (18)/(19) and generator (17): convex quadratics.

Each map c0 + c1*x + c2*x^2 (c1 > 0, c2 >= 0) is used through its non-decreasing convex
extension: constant at its minimum left of the vertex -c1/(2 c2). This is what the monotonicity
bounds (21)-(23) enforce, and it keeps every composition in f_phi convex.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class QuadraticMap:
    """y = c0 + c1*x + c2*x^2, per step (arrays broadcast) or constant."""

    c0: np.ndarray | float
    c1: np.ndarray | float
    c2: np.ndarray | float

    def vertex(self) -> np.ndarray:
        """Left end of the monotone region: -c1/(2 c2), -inf where c2 = 0."""
        if np.ndim(self.c1) == 0 and np.ndim(self.c2) == 0:
            # Scalar maps (the gas turbine's and generator's): the same division in floats.
            c2_ = float(self.c2)
            return np.asarray(-float(self.c1) / (2.0 * c2_) if c2_ > 0.0 else -np.inf)
        c1 = np.asarray(self.c1, dtype=float)
        c2 = np.asarray(self.c2, dtype=float)
        with np.errstate(divide="ignore"):
            return np.where(c2 > 0.0, -c1 / (2.0 * np.where(c2 > 0.0, c2, 1.0)), -np.inf)

    def __call__(self, x: np.ndarray | float) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return self.c0 + (self.c1 + self.c2 * x) * x

    def monotone(self, x: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, first and second derivative of the non-decreasing extension."""
        x = np.maximum(np.asarray(x, dtype=float), self.vertex())
        value = np.asarray(self.c0 + (self.c1 + self.c2 * x) * x, dtype=float)
        d1 = np.asarray(self.c1 + 2.0 * self.c2 * x, dtype=float)
        d2 = np.broadcast_to(2.0 * np.asarray(self.c2, dtype=float), np.shape(x)).copy()
        return value, d1, d2

    def inverse(self, y: np.ndarray | float) -> np.ndarray:
        """The x >= vertex with map(x) = y (y below the minimum maps to the vertex)."""
        if np.ndim(y) == 0 and np.ndim(self.c0) == 0 and np.ndim(self.c1) == 0 \
                and np.ndim(self.c2) == 0:
            # A scalar map at one value (the generator's at the gas turbine's bounds): the
            # same operations in floats; a division by zero takes the array path's inf/NaN.
            x = _scalar_inverse(float(y), float(self.c0), float(self.c1), float(self.c2))
            if x is not None:
                return np.asarray(x)
        y = np.asarray(y, dtype=float)
        c0 = np.asarray(self.c0, dtype=float)
        c1 = np.asarray(self.c1, dtype=float)
        c2 = np.asarray(self.c2, dtype=float)
        quad = c2 > 0.0
        safe_c2 = np.where(quad, c2, 1.0)
        disc = np.maximum(c1 * c1 - 4.0 * safe_c2 * (c0 - y), 0.0)
        # Rationalised root, accurate as c2 -> 0.
        root_quad = 2.0 * (y - c0) / (c1 + np.sqrt(disc))
        return np.where(quad, root_quad, (y - c0) / c1)

    def inverse_derivatives(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x = map^{-1}(y) with dx/dy = 1/map'(x) and d2x/dy2 = -map''(x)/map'(x)^3 (concave)."""
        x = self.inverse(y)
        d1 = self.c1 + 2.0 * self.c2 * x
        d1 = np.maximum(d1, 1e-12)
        return x, 1.0 / d1, -2.0 * self.c2 / d1**3


def _scalar_inverse(y: float, c0: float, c1: float, c2: float) -> float | None:
    """QuadraticMap.inverse of scalars in floats (None where it would divide by zero)."""
    quad = c2 > 0.0
    safe_c2 = c2 if quad else 1.0
    disc = max(c1 * c1 - 4.0 * safe_c2 * (c0 - y), 0.0)
    try:
        if quad:
            return 2.0 * (y - c0) / (c1 + math.sqrt(disc))
        return (y - c0) / c1
    except (ZeroDivisionError, OverflowError):
        return None
