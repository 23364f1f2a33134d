"""Closed-form Lambertian scenes for the normal-recovery tests (orthographic, pixel units).

A surface is a height field z(x, y) in the camera frame (x right, y down, z forward, in pixels);
its camera-facing unit normal is (z_x, z_y, -1) / sqrt(1 + z_x² + z_y²).
"""

from __future__ import annotations

import numpy as np


def grid(size: int):
    """Pixel-centre coordinates relative to the image centre: x, y : (size, size) float64."""
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64)
    c = (size - 1) / 2
    return xx - c, yy - c


def normals_from_slopes(zx, zy) -> np.ndarray:
    """Height-field slopes (H, W) -> unit camera-facing normals (H, W, 3) float64."""
    n = np.stack([zx, zy, -np.ones_like(zx)], axis=2)
    return n / np.linalg.norm(n, axis=2, keepdims=True)


def sphere_slopes(size: int, radius: float, *, convex: bool):
    """Slopes of a sphere's front (convex) or back (concave bowl) surface, and its disc mask."""
    x, y = grid(size)
    rho2 = x ** 2 + y ** 2
    inside = rho2 < (radius - 1.0) ** 2
    h = np.sqrt(np.maximum(radius ** 2 - rho2, 1e-9))
    s = 1.0 if convex else -1.0          # z = -h (convex) or +h (bowl), up to a constant
    return s * x / h, s * y / h, inside


def groove_slopes(size: int, *, depth: float = 1.2, width: float = 1.6, spacing: float = 9.0,
                  angle_deg: float = 20.0, bumps: float = 0.6):
    """Slopes of wrinkle-like grooves (parallel Gaussian troughs) plus smooth bumps.

    Returns zx, zy : (H, W) float64 and the groove region (H, W) bool (within 2 widths of a
    trough)."""
    x, y = grid(size)
    a = np.radians(angle_deg)
    s = x * np.cos(a) + y * np.sin(a)                # across the grooves
    k = np.round(s / spacing)
    d = s - k * spacing                              # distance to the nearest trough
    g = np.exp(-d ** 2 / (2 * width ** 2))
    dh_ds = depth * d / width ** 2 * g               # h = -depth * g (a trough, away from camera)
    # A trough is further from the camera: z grows, so dz/ds = -dh/ds with h measured towards it.
    zs = dh_ds
    zx, zy = zs * np.cos(a), zs * np.sin(a)
    f = 2 * np.pi / 23.0
    zx = zx + bumps * f * np.cos(f * x) * np.sin(f * y)
    zy = zy + bumps * f * np.sin(f * x) * np.cos(f * y)
    return zx, zy, np.abs(d) < 2 * width


def render(normals, light_dir, *, albedo=1.0, ambient=0.0, noise=0.0, rng=None) -> np.ndarray:
    """Lambertian image albedo * (max(n·L, 0) + ambient) (+ Gaussian noise), (H, W, 3) float32."""
    L = np.asarray(light_dir, np.float64)
    L = L / np.linalg.norm(L, axis=-1, keepdims=True)
    shade = np.maximum(np.sum(normals * L, axis=-1), 0.0) + ambient
    img = np.repeat((np.asarray(albedo) * shade)[..., None], 3, axis=2)
    if noise:
        img = img + rng.normal(0.0, noise, img.shape)
    return img.astype(np.float32)


def angular_error_deg(a, b) -> np.ndarray:
    """Angle between unit-ish vector fields (..., 3), degrees."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-300)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-300)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)
