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
    """Cubic smooth maximum of a and b with blend width k: C2, exact max where |a - b| >= k."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    h = np.clip(k - np.abs(a - b), 0.0, None) / k
    return np.maximum(a, b) + h * h * h * k / 6.0


def smin(a, b, k: float) -> np.ndarray:
    """Cubic smooth minimum (see smax)."""
    return -smax(-np.asarray(a), -np.asarray(b), k)


class Bins:
    """Points (x, y) binned on a coarse grid, so a local term evaluates only the points near it.

    ``index(x0, x1, y0, y1)`` returns the indices (int64) of all points in the bins that meet the
    box (a superset of the points inside it); every point is in exactly one bin.
    """

    def __init__(self, x: np.ndarray, y: np.ndarray, cell: float = 8.0):
        self.x = np.ascontiguousarray(x, np.float64).ravel()
        self.y = np.ascontiguousarray(y, np.float64).ravel()
        self.cell = cell
        if self.x.size == 0:
            self.x0 = self.y0 = 0.0
            self.nx = self.ny = 1
            self.order = np.zeros(0, np.int64)
            self.starts = np.zeros(2, np.int64)
            return
        self.x0, self.y0 = float(self.x.min()), float(self.y.min())
        ix = ((self.x - self.x0) / cell).astype(np.int64)
        iy = ((self.y - self.y0) / cell).astype(np.int64)
        self.nx, self.ny = int(ix.max()) + 1, int(iy.max()) + 1
        key = iy * self.nx + ix
        self.order = np.argsort(key, kind="stable")
        self.starts = np.searchsorted(key[self.order], np.arange(self.nx * self.ny + 1))

    def index(self, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
        ix0 = max(int(np.floor((x0 - self.x0) / self.cell)), 0)
        ix1 = min(int(np.floor((x1 - self.x0) / self.cell)), self.nx - 1)
        iy0 = max(int(np.floor((y0 - self.y0) / self.cell)), 0)
        iy1 = min(int(np.floor((y1 - self.y0) / self.cell)), self.ny - 1)
        if ix0 > ix1 or iy0 > iy1:
            return np.zeros(0, np.int64)
        rows = np.arange(iy0, iy1 + 1) * self.nx
        lo, hi = self.starts[rows + ix0], self.starts[rows + ix1 + 1]
        if len(lo) == 1:
            return self.order[lo[0]:hi[0]]
        return np.concatenate([self.order[a:b] for a, b in zip(lo, hi)])

    def add(self, out: np.ndarray, box, fn) -> None:
        """out.flat[i] += fn(x_i, y_i) for the points i near box = (x0, x1, y0, y1)."""
        i = self.index(*box)
        if i.size:
            out.ravel()[i] += fn(self.x[i], self.y[i])

    def add_gauss(self, out: np.ndarray, amp: float, x0, y0, sx, sy, mirrored=False) -> None:
        """out += amp * gauss(x0, y0, sx, sy) (and its mirror at -x0), cut at 6 sigma."""
        for cx in ((x0, -x0) if mirrored else (x0,)):
            self.add(out, (cx - 6 * sx, cx + 6 * sx, y0 - 6 * sy, y0 + 6 * sy),
                     lambda x, y, cx=cx: amp * gauss(x, y, cx, y0, sx, sy))
