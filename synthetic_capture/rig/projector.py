"""The projector: its optional pattern image and its irradiance law in closed form.

Mitsuba's ``projector`` emitter with scale s and image value p puts on a surface point at
distance d, seen θ_e off the optical axis, with its normal θ_s away from the light direction

    E = π · s · p · cos θ_s / (d² · cos³ θ_e)            (docs/design.md §7, measured)

We call I0 = π · s the projector's *intensity* (its on-axis radiant intensity), so that on the
axis E = I0 cos θ_s / d², the point-light law the thesis's shading model assumes.
"""

from __future__ import annotations

import math

import numpy as np

from facedetail.errors import InputError
from facedetail.formats.exr import read_exr
from facedetail.formats.images import read_png, srgb_to_linear


def mitsuba_scale(intensity: float) -> float:
    """Mitsuba's projector ``scale`` for an on-axis radiant intensity I0: s = I0 / π."""
    return float(intensity) / math.pi


def load_pattern(path: str, field: str = "light.pattern", file: str | None = None) -> np.ndarray:
    """The projected image as linear RGB, (H, W, 3) float32, row 0 at the top of the image.

    PNG is decoded through the sRGB curve; EXR is taken as linear (its RGB layer, or its only
    layer). Raises InputError naming ``field`` if the file cannot be used.
    """
    try:
        if path.lower().endswith(".png"):
            raw = read_png(path)
            img = srgb_to_linear(raw.astype(np.float32) / float(np.iinfo(raw.dtype).max))
        else:
            layers = read_exr(path)
            img = layers.get("RGB", next(iter(layers.values())) if len(layers) == 1 else None)
            if img is None:
                raise InputError(path, None, f"expected an RGB layer, got {sorted(layers)}")
    except InputError as exc:
        raise InputError(file, field, str(exc)) from None
    img = np.asarray(img, np.float32)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] < 3:
        raise InputError(file, field, f"{path}: expected an RGB image, got shape {img.shape}")
    img = img[..., :3]
    if not np.isfinite(img).all() or img.min() < 0:
        raise InputError(file, field, f"{path}: expected finite values >= 0")
    return np.ascontiguousarray(img)


SPECKLE_SIZE = 512      # speckle cells across the projector's field (~0.7 mm at the face)
SPECKLE_SEED = 15       # the speckle is a property of the rig, the same for every capture


def speckle_pattern(size: int = SPECKLE_SIZE, seed: int = SPECKLE_SEED) -> np.ndarray:
    """The projector's stereo frame: a random binary speckle, (size, size, 3) float32 in
    {0, 1} (half the cells lit, so the mean irradiance is half the uniform light's)."""
    rng = np.random.default_rng(seed)
    cells = (rng.random((size, size)) < 0.5).astype(np.float32)
    return np.ascontiguousarray(np.repeat(cells[..., None], 3, axis=2))


def irradiance(points_mm: np.ndarray, normals: np.ndarray, position_mm, direction,
               intensity: float) -> np.ndarray:
    """Closed-form irradiance of a uniform projector, (N,) float64 (W/mm² for I0 in W/sr).

    points_mm, normals : (N, 3); position_mm : (3,); direction : (3,) unit optical axis.
    E = I0 · max(cos θ_s, 0) / (d² cos³ θ_e); no shadowing, no field-of-view cut-off.
    """
    p = np.asarray(points_mm, np.float64)
    to_light = np.asarray(position_mm, np.float64) - p
    d = np.linalg.norm(to_light, axis=1)
    wl = to_light / d[:, None]
    cos_s = np.maximum((np.asarray(normals, np.float64) * wl).sum(1), 0.0)
    cos_e = (-wl) @ np.asarray(direction, np.float64)
    return intensity * cos_s / (d ** 2 * cos_e ** 3)
