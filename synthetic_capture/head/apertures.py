"""Lens-shaped openings in the skin: the eye fissures and the mouth slit.

An aperture is the region between an upper and a lower margin that meet at two corners. Its
material can be squeezed towards the *meeting line* (the eye closes, the mouth is sealed at rest)
while the skin beyond the margins follows, stretched, so the UV layout stays fixed: the eye's
texels are always the eye, the mouth slit's texels always the inside of the mouth.
Canonical coordinates (coords.py); all functions are vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fields import smoothstep


@dataclass(frozen=True)
class Lens:
    """Corners (x_in, y_in), (x_out, y_out) with x_in < x_out; half heights above/below the line."""

    x_in: float
    y_in: float
    x_out: float
    y_out: float
    h_up: float
    h_lo: float
    skew_up: float = 0.0     # moves the highest point of the upper margin along the lens
    skew_lo: float = 0.0
    bow: float = 0.0         # the meeting line's bend (positive: up in the middle)
    mirrored: bool = False   # evaluate at |x| (a left/right pair of lenses)
    power: float = 1.5       # margin shape (1 - s^2)^power; > 1 keeps the squeeze C1 at the corners

    def local(self, x, y):
        """(s, eta, hu, hl): s in [-1, 1] across the lens (|s| >= 1 outside), eta = y - line,
        hu, hl >= 0 the half heights at s (0 beyond the corners)."""
        ax = np.abs(x) if self.mirrored else np.asarray(x, np.float64)
        xc, hw = 0.5 * (self.x_in + self.x_out), 0.5 * (self.x_out - self.x_in)
        s = (ax - xc) / hw
        t = np.clip(0.5 * (s + 1.0), 0.0, 1.0)
        q = np.clip(1.0 - s * s, 0.0, None) ** self.power
        line = self.y_in + (self.y_out - self.y_in) * t + self.bow * (1.0 - s * s)
        hu = self.h_up * q * (1.0 + self.skew_up * s)
        hl = self.h_lo * q * (1.0 + self.skew_lo * s)
        return s, np.asarray(y) - line, hu, hl

    def inside_depth(self, x, y) -> np.ndarray:
        """Vertical distance inside the lens to its nearer margin (negative outside, and at
        least 1 unit negative beyond the corners)."""
        s, eta, hu, hl = self.local(x, y)
        return np.where(np.abs(s) < 1.0, np.minimum(hu - eta, eta + hl), -1.0 - np.abs(eta))

    def relative_height(self, x, y) -> np.ndarray:
        """0 at the upper margin .. 1 at the lower margin, clipped; for points in the lens."""
        s, eta, hu, hl = self.local(x, y)
        return np.clip((hu - eta) / np.maximum(hu + hl, 1e-9), 0.0, 1.0)

    def squeeze(self, x, y, open_up, open_lo, reach_up: float, reach_lo: float) -> np.ndarray:
        """Vertical displacement that scales the lens's upper half to ``open_up`` and its lower
        half to ``open_lo`` of their size (arrays or scalars in (0, 1]); the skin beyond each
        margin follows, the shift fading out over ``reach_up`` / ``reach_lo``. Returns dy."""
        s, eta, hu, hl = self.local(x, y)
        cu, cl = 1.0 - np.asarray(open_up), 1.0 - np.asarray(open_lo)
        fade_u = 1.0 - smoothstep(0.0, reach_up, eta - hu)
        fade_l = 1.0 - smoothstep(0.0, reach_lo, -eta - hl)
        return np.where(eta >= hu, -cu * hu * fade_u,
               np.where(eta >= 0.0, -cu * eta,
               np.where(eta >= -hl, -cl * eta, cl * hl * fade_l)))
