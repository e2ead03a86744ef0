"""Shape-preserving piecewise cubic Hermite interpolation (PCHIP, Fritsch-Carlson slopes with
the three-point end rule), the interpolant of the flight plan's waypoints.

The same curve as SciPy's ``PchipInterpolator(x, y, extrapolate=True)`` (the tests compare
them), written out here because importing ``scipy.interpolate`` costs every ROS node about 0.8 s
of CPU at start-up, a third of a ``make flight``. Beyond the end points the end cubics are
extended, as SciPy does.
"""

from __future__ import annotations

import numpy as np


class Pchip:
    """y(t) through the points (x, y), x strictly increasing, with derivatives of any order."""

    def __init__(self, x: np.ndarray, y: np.ndarray) -> None:
        self.x = np.asarray(x, dtype=float)
        yy = np.asarray(y, dtype=float)
        if self.x.ndim != 1 or self.x.shape != yy.shape or len(self.x) < 2:
            raise ValueError("pchip: x and y must be 1-D arrays of the same length >= 2")
        h = np.diff(self.x)
        if not (np.all(np.isfinite(self.x)) and np.all(np.isfinite(yy)) and np.all(h > 0)):
            raise ValueError("pchip: x must be finite and strictly increasing, y finite")
        m = np.diff(yy) / h
        d = _slopes(h, m)
        # Power basis per interval in s = t - x_k: ((c0 s + c1) s + c2) s + c3.
        self._c = np.vstack([(d[:-1] + d[1:] - 2.0 * m) / (h * h),
                             (3.0 * m - 2.0 * d[:-1] - d[1:]) / h,
                             d[:-1], yy[:-1]])

    @classmethod
    def _piecewise(cls, x: np.ndarray, coefficients: np.ndarray) -> Pchip:
        curve = object.__new__(cls)
        curve.x, curve._c = x, coefficients
        return curve

    @classmethod
    def from_pieces(cls, x: np.ndarray, coefficients: np.ndarray) -> Pchip:
        """A piecewise cubic of breakpoints ``x`` and, per interval k, the power-basis
        coefficients (rows c0..c3 of ((c0 s + c1) s + c2) s + c3, s = t - x_k), such as an
        amended flight profile spliced from pieces of others (hybrid_em.profile)."""
        x = np.asarray(x, dtype=float)
        c = np.asarray(coefficients, dtype=float)
        if x.ndim != 1 or len(x) < 2 or c.shape != (4, len(x) - 1):
            raise ValueError("pchip: x must be 1-D of length >= 2, coefficients 4 x (len(x)-1)")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(c)) and np.all(np.diff(x) > 0)):
            raise ValueError("pchip: x must be finite and strictly increasing, "
                             "coefficients finite")
        return cls._piecewise(x, c)

    @property
    def coefficients(self) -> np.ndarray:
        """Per interval, the power-basis coefficients (see :meth:`from_pieces`)."""
        return self._c

    def derivative(self, nu: int = 1) -> Pchip:
        """The nu-th derivative as a piecewise polynomial of the same breakpoints."""
        if nu < 0:
            raise ValueError("pchip: the derivative order must be >= 0")
        c = self._c
        for _ in range(nu):
            degree = c.shape[0] - 1
            if degree == 0:
                c = np.zeros((1, c.shape[1]))
                break
            c = c[:-1] * np.arange(degree, 0, -1)[:, None]
        return self._piecewise(self.x, c)

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        # Interval k with x_k <= t < x_{k+1}; the ends extend the first and last cubics.
        k = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, len(self.x) - 2)
        s = t - self.x[k]
        out = self._c[0, k] * np.ones_like(s)
        for row in self._c[1:]:
            out = out * s + row[k]
        return out


def _slopes(h: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Knot slopes: the weighted harmonic mean of the adjacent secants where they agree in
    sign (zero where they do not, or one is flat), the three-point rule at the ends."""
    if len(m) == 1:
        return np.array([m[0], m[0]])
    d = np.zeros(len(m) + 1)
    w1 = 2.0 * h[1:] + h[:-1]
    w2 = h[1:] + 2.0 * h[:-1]
    flat = (np.sign(m[1:]) != np.sign(m[:-1])) | (m[1:] == 0.0) | (m[:-1] == 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        mean = (w1 / m[:-1] + w2 / m[1:]) / (w1 + w2)
        d[1:-1] = np.where(flat, 0.0, 1.0 / mean)
    d[0] = _end_slope(h[0], h[1], m[0], m[1])
    d[-1] = _end_slope(h[-1], h[-2], m[-1], m[-2])
    return d


def _end_slope(h0: float, h1: float, m0: float, m1: float) -> float:
    """Three-point estimate at an end, kept shape-preserving."""
    d = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if np.sign(d) != np.sign(m0):
        return 0.0
    if np.sign(m0) != np.sign(m1) and abs(d) > 3.0 * abs(m0):
        return 3.0 * m0
    return float(d)
