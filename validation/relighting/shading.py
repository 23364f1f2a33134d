"""Per-pixel shading with the rig's light model: Lambertian skin under a projector, plus the
uniform ambient, without shadows.

Used by the detail-only relighting (validation.scoring.center_view): a method's recovered normals
and the true normals are shaded at the *true* surface points with the true albedo, so that the
score sees the normals and nothing else (no geometry error, no renderer noise).

    L = ρ · (E / π + A),   E = I0 · max(cos θ_s, 0) / (d² cos³ θ_e)

E is the projector's irradiance (synthetic_capture.rig.projector.irradiance, the law the
renderer follows, docs/design.md §7), ρ the albedo, A the ambient radiance of a white surface.
"""

from __future__ import annotations

import math

import numpy as np


class ProjectorAt:
    """A projector's light at fixed surface points: the direction to it and the irradiance
    factor I0 / (d² cos³ θ_e) of each point, computed once, so that any number of normal
    fields are shaded at those points for the cost of a dot product each.

    points_mm : (N, 3); light_mm, target_mm : (3,); intensity : on-axis radiant intensity I0.
    """

    def __init__(self, points_mm: np.ndarray, light_mm, target_mm, intensity: float):
        light = np.asarray(light_mm, np.float64)
        axis = np.asarray(target_mm, np.float64) - light
        axis /= np.linalg.norm(axis)
        to_light = light - np.asarray(points_mm, np.float64)
        d = np.linalg.norm(to_light, axis=1)
        self.to_light = to_light / d[:, None]                 # (N, 3) unit
        cos_e = (-self.to_light) @ axis
        self.factor = intensity / (d ** 2 * cos_e ** 3)       # (N,)

    def radiance(self, normals: np.ndarray, albedo: np.ndarray, ambient: float) -> np.ndarray:
        """(N, 3) linear RGB: ρ · (E / π + A) with E = factor · max(n·l, 0); normals unit."""
        cos_s = np.maximum(np.einsum("ij,ij->i", np.asarray(normals, np.float64),
                                     self.to_light), 0.0)
        return np.asarray(albedo, np.float64) * (self.factor * cos_s / math.pi + ambient)[:, None]


def lambert_projector(points_mm: np.ndarray, normals: np.ndarray, albedo: np.ndarray,
                      light_mm: np.ndarray, target_mm: np.ndarray, intensity: float,
                      ambient: float) -> np.ndarray:
    """Radiance of Lambertian points lit by a projector at ``light_mm`` aimed at
    ``target_mm``.

    points_mm, normals, albedo : (N, 3) (normals unit; albedo linear RGB); light_mm,
    target_mm : (3,); intensity : on-axis radiant intensity I0; ambient : A. Returns (N, 3)
    float64 linear RGB. E is synthetic_capture.rig.projector.irradiance's law (a test holds
    the two together).
    """
    return ProjectorAt(points_mm, light_mm, target_mm, intensity).radiance(normals, albedo,
                                                                          ambient)
