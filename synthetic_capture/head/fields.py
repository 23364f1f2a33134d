"""Smooth analytic field primitives the head is sculpted from (all vectorised, float64).

Compact bumps have exact zeros outside their support, so a feature or a wrinkle that uses them
touches nothing outside its region.
"""

from __future__ import annotations

import numpy as np


def smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    """C1 Hermite step: 0 for x <= e0, 1 for x >= e1 (e0 > e1 allowed: a falling step)."""
    t = np.clip((np.asarray(x, np.float64) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def smootherstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    """C2 quintic step: 0 for x <= e0, 1 for x >= e1."""
    t = np.clip((np.asarray(x, np.float64) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * t * (t * (6.0 * t - 15.0) + 10.0)


def bump(x, y, x0, y0, sx, sy) -> np.ndarray:
    """Compact C2 bump (1 - rho^2)^3, rho^2 = ((x-x0)/sx)^2 + ((y-y0)/sy)^2; 0 where rho >= 1."""
    r2 = ((np.asarray(x) - x0) / sx) ** 2 + ((np.asarray(y) - y0) / sy) ** 2
    w = np.clip(1.0 - r2, 0.0, None)
    return w * w * w


def gauss(x, y, x0, y0, sx, sy) -> np.ndarray:
    """Gaussian exp(-((x-x0)/sx)^2/2 - ((y-y0)/sy)^2/2)."""
    return np.exp(-0.5 * (((np.asarray(x) - x0) / sx) ** 2 + ((np.asarray(y) - y0) / sy) ** 2))


def gauss1(t, s) -> np.ndarray:
    """1-D Gaussian exp(-(t/s)^2/2)."""
    return np.exp(-0.5 * (np.asarray(t) / s) ** 2)


def window(t, half: float, soft: float) -> np.ndarray:
    """Compact plateau window: 1 for |t| <= half - soft, 0 for |t| >= half, C1 in between."""
    return smoothstep(half, half - soft, np.abs(np.asarray(t, np.float64)))


def smax(a, b, k: float) -> np.ndarray:
    """Polynomial smooth maximum of a and b with blend width k (C1; exact max when |a-b| >= k)."""
    h = np.clip(0.5 + 0.5 * (a - b) / k, 0.0, 1.0)
    return b + (a - b) * h + k * h * (1.0 - h)


def smin(a, b, k: float) -> np.ndarray:
    """Polynomial smooth minimum (see smax)."""
    return -smax(-np.asarray(a), -np.asarray(b), k)
