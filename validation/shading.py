"""Per-pixel shading with the rig's light model: Lambertian skin under a projector, plus the
uniform ambient, without shadows.

Used by the detail-only relighting (validation.center_view): a method's recovered normals and
the true normals are shaded at the *true* surface points with the true albedo, so that the
score sees the normals and nothing else (no geometry error, no renderer noise).

    L = ρ · (E / π + A),   E = I0 · max(cos θ_s, 0) / (d² cos³ θ_e)

E is the projector's irradiance (synthetic_capture.rig.projector.irradiance, the law the
renderer follows, DESIGN.md §7), ρ the albedo, A the ambient radiance of a white surface.
"""

from __future__ import annotations

import math

import numpy as np

from synthetic_capture.rig.projector import irradiance


def lambert_projector(points_mm: np.ndarray, normals: np.ndarray, albedo: np.ndarray,
                      light_mm: np.ndarray, target_mm: np.ndarray, intensity: float,
                      ambient: float) -> np.ndarray:
    """Radiance of Lambertian points lit by a projector at ``light_mm`` aimed at
    ``target_mm``.

    points_mm, normals, albedo : (N, 3) (normals unit; albedo linear RGB); light_mm,
    target_mm : (3,); intensity : on-axis radiant intensity I0; ambient : A. Returns (N, 3)
    float64 linear RGB.
    """
    light = np.asarray(light_mm, np.float64)
    axis = np.asarray(target_mm, np.float64) - light
    axis /= np.linalg.norm(axis)
    e = irradiance(points_mm, normals, light, axis, intensity)
    return np.asarray(albedo, np.float64) * (e[:, None] / math.pi + ambient)
