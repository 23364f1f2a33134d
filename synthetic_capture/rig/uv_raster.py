"""Rasterise a mesh's UV layout: which triangle covers each texel centre, and where.

Texel (row r, column c) of a T×T map has its centre at uv = ((c + 0.5) / T, (r + 0.5) / T):
row 0 is v = 0, as in Mitsuba's bitmap texture (no flip).
"""

from __future__ import annotations

import numpy as np

_SMALL = 8  # triangles whose texel box is at most this wide go through the vectorised path


def rasterise_uv(uv: np.ndarray, faces: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Per texel: the covering face (T, T) int64 (-1 = none) and its barycentrics (T, T, 3).

    uv : (V, 2) in [0, 1]; faces : (F, 3). A texel centre on a shared edge goes to one of the
    faces sharing it (deterministically). Degenerate (zero-area) UV triangles are skipped.
    """
    uv = np.asarray(uv, np.float64)
    f = np.asarray(faces, np.int64)
    p = uv[f] * size - 0.5  # (F, 3, 2) in texel-centre coordinates
    x, y = p[..., 0], p[..., 1]
    x0 = np.maximum(np.ceil(x.min(1)), 0).astype(np.int64)
    x1 = np.minimum(np.floor(x.max(1)), size - 1).astype(np.int64)
    y0 = np.maximum(np.ceil(y.min(1)), 0).astype(np.int64)
    y1 = np.minimum(np.floor(y.max(1)), size - 1).astype(np.int64)
    det = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    ok = (x1 >= x0) & (y1 >= y0) & (np.abs(det) > 1e-14)
    face_id = np.full((size, size), -1, np.int64)
    bary = np.zeros((size, size, 3))
    w, h = x1 - x0 + 1, y1 - y0 + 1
    small = ok & (w <= _SMALL) & (h <= _SMALL)
    idx = np.nonzero(small)[0]
    for dy in range(_SMALL):
        for dx in range(_SMALL):
            sel = idx[(dx < w[idx]) & (dy < h[idx])]
            _fill(face_id, bary, sel, x0[sel] + dx, y0[sel] + dy, x[sel], y[sel], det[sel])
    for i in np.nonzero(ok & ~small)[0]:
        cx, cy = np.meshgrid(np.arange(x0[i], x1[i] + 1), np.arange(y0[i], y1[i] + 1))
        cx, cy = cx.ravel(), cy.ravel()
        sel = np.full(len(cx), i)
        _fill(face_id, bary, sel, cx, cy, x[sel], y[sel], det[sel])
    return face_id, bary


def _fill(face_id, bary, sel, cx, cy, x, y, det) -> None:
    """Barycentrics of texel centres (cx, cy) in triangles ``sel``; write those inside."""
    if len(sel) == 0:
        return
    b1 = ((cx - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (cy - y[:, 0])) / det
    b2 = ((x[:, 1] - x[:, 0]) * (cy - y[:, 0]) - (cx - x[:, 0]) * (y[:, 1] - y[:, 0])) / det
    b0 = 1.0 - b1 - b2
    eps = -1e-9
    inside = (b0 >= eps) & (b1 >= eps) & (b2 >= eps)
    r, c = cy[inside], cx[inside]
    face_id[r, c] = sel[inside]
    bary[r, c] = np.stack([b0, b1, b2], axis=1)[inside]


def interpolate(values: np.ndarray, faces: np.ndarray, face_id: np.ndarray,
                bary: np.ndarray) -> np.ndarray:
    """Barycentric interpolation of per-vertex ``values`` (V, C) at every covered texel.

    Returns (T, T, C) float64, 0 where face_id < 0.
    """
    f = np.asarray(faces, np.int64)
    covered = face_id >= 0
    out = np.zeros(face_id.shape + (values.shape[1],))
    tri = f[face_id[covered]]  # (N, 3)
    b = bary[covered]
    out[covered] = sum(b[:, k, None] * values[tri[:, k]] for k in range(3))
    return out
