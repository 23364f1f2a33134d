"""Rasterise a mesh's UV layout: which triangle covers each texel centre, and where.

Texel (row r, column c) of a T×T map has its centre at uv = ((c + 0.5) / T, (r + 0.5) / T):
row 0 is v = 0, as in Mitsuba's bitmap texture (no flip). A thin adapter over the method's
rasteriser (facedetail.geometry.raster), so that the truth and the method map UV space identically.
"""

from __future__ import annotations

import numpy as np

from facedetail.geometry.raster import interpolate as _interpolate
from facedetail.geometry.surface_maps import uv_texel_grid


def rasterise_uv(uv: np.ndarray, faces: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Per texel: the covering face (T, T) int64 (-1 = none) and its barycentrics (T, T, 3)."""
    face_id, bary = uv_texel_grid(np.asarray(uv, np.float64), np.asarray(faces, np.int64), size)
    return face_id.astype(np.int64), bary.astype(np.float64)


def interpolate(values: np.ndarray, faces: np.ndarray, face_id: np.ndarray,
                bary: np.ndarray) -> np.ndarray:
    """Barycentric interpolation of per-vertex ``values`` (V, C) at every covered texel.

    Returns (T, T, C) float64, 0 where face_id < 0.
    """
    out, mask = _interpolate(face_id, bary, np.asarray(faces, np.int64),
                             np.asarray(values, np.float64))
    return np.where(mask[..., None], np.asarray(out, np.float64), 0.0)
