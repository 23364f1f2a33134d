"""The one UV layout every head shares, and the coordinates built on it.

A surface point is named by its UV coordinates (u right, v up, both in [0, 1]). They map, by two
fixed monotone warps, to a longitude theta (0 at the face front, +Z; positive towards the
subject's left, world +X) and a latitude phi (positive up), and from there to *canonical*
coordinates (x, y) = R0 * (theta, phi) in millimetre-like units on a sphere of radius R0. Every
feature, wrinkle, marker and albedo layer is defined in canonical coordinates, so all identities,
resolutions and the generic head agree texel by texel (as registered scans of a morphable model do).

The warps give the face (ear to ear, neck to hairline) most of the texture; the back, the crown
and the neck below the jaw get a fraction. They do not depend on the mesh resolution. The latitude
runs from PHI_MIN, the open rim on the underside of the neck's base (anatomy.py: the neck column
ends on a cut plane; the rim is a small hole in it, out of the cameras' sight), to the crown.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .fields import smoothstep

R0 = 100.0                       # mm: canonical units are arc lengths on a sphere of this radius
PHI_MIN = np.deg2rad(-82.0)      # the open rim, in the cut plane under the neck's base
PHI_MAX = np.deg2rad(90.0)       # the crown
CROWN_DENSITY = 0.18             # texture density (per radian, face = 1) over the crown
NECK_DENSITY = 0.08              # and over the neck below the jaw (steep rays: ~14 mm a degree)
_TABLE = 16385


def _density_theta(theta: np.ndarray) -> np.ndarray:
    a = np.abs(np.rad2deg(theta))
    return 1.0 - 0.78 * smoothstep(92.0, 125.0, a)


def _density_phi(phi: np.ndarray) -> np.ndarray:
    """Texture density in latitude: 1 over the face, falling to CROWN_DENSITY above the
    hairline and, in two steps under the jaw, to NECK_DENSITY down the neck (gently: a steep
    change of density would turn thin UV triangles inside out on the surface). The face keeps
    78 % of v (79 % when the surface stopped under the jaw, at -64 deg)."""
    d = np.rad2deg(phi)
    return (1.0 - (1.0 - CROWN_DENSITY) * smoothstep(56.0, 75.0, d)
            - 0.35 * smoothstep(-58.0, -64.0, d) - (0.65 - NECK_DENSITY) * smoothstep(-63.0, -78.0, d))


class _Warp:
    """Monotone map between a parameter in [0, 1] and an angle in [lo, hi], by a tabulated CDF."""

    def __init__(self, lo: float, hi: float, density):
        self.angle = np.linspace(lo, hi, _TABLE)
        w = density(self.angle)
        cdf = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]))])
        self.param = cdf / cdf[-1]

    def to_angle(self, p: np.ndarray) -> np.ndarray:
        return np.interp(p, self.param, self.angle)

    def to_param(self, a: np.ndarray) -> np.ndarray:
        return np.interp(a, self.angle, self.param)


@lru_cache(maxsize=None)
def _warps() -> tuple[_Warp, _Warp]:
    return _Warp(-np.pi, np.pi, _density_theta), _Warp(PHI_MIN, PHI_MAX, _density_phi)


def u_to_theta(u) -> np.ndarray:
    """Longitude (rad) of UV coordinate u."""
    return _warps()[0].to_angle(np.asarray(u, np.float64))


def v_to_phi(v) -> np.ndarray:
    """Latitude (rad) of UV coordinate v."""
    return _warps()[1].to_angle(np.asarray(v, np.float64))


def theta_to_u(theta) -> np.ndarray:
    return _warps()[0].to_param(np.asarray(theta, np.float64))


def phi_to_v(phi) -> np.ndarray:
    return _warps()[1].to_param(np.asarray(phi, np.float64))


def u_to_x(u) -> np.ndarray:
    """Canonical x (mm-like) of UV coordinate u."""
    return R0 * u_to_theta(u)


def v_to_y(v) -> np.ndarray:
    """Canonical y (mm-like) of UV coordinate v."""
    return R0 * v_to_phi(v)


def x_to_u(x) -> np.ndarray:
    return theta_to_u(np.asarray(x, np.float64) / R0)


def y_to_v(y) -> np.ndarray:
    return phi_to_v(np.asarray(y, np.float64) / R0)


def directions(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Unit ray directions (..., 3) from the head centre for canonical (x, y)."""
    th, ph = np.asarray(x) / R0, np.asarray(y) / R0
    c = np.cos(ph)
    return np.stack([c * np.sin(th), np.sin(ph), c * np.cos(th)], axis=-1)


def canonical_of_world(p) -> tuple[float, float]:
    """Canonical (x, y) of the ray through a world point (X, Y, Z) in mm (for placing features)."""
    X, Y, Z = (float(c) for c in p)
    return R0 * np.arctan2(X, Z), R0 * np.arctan2(Y, np.hypot(X, Z))


def texel_centres(T: int) -> tuple[np.ndarray, np.ndarray]:
    """UV coordinates of texel centres: u of the T columns and v of the T rows (row 0 is v = 0)."""
    c = (np.arange(T) + 0.5) / T
    return c, c.copy()
