"""Texels and UV points of an arbitrary UV layout (islands, gaps) on a triangle mesh.

UV maps are (T, T[, C]) with row 0 at v = 0 and texel centres at (k + 0.5) / T, as the
procedural head's. Unlike its layout, an imported one need not cover the UV square: texels
outside every triangle are *uncovered* (uv_mask False).
"""

from __future__ import annotations

import numpy as np

from synthetic_capture.head.mesh import barycentric, texel_faces


def texel_lookup(uv: np.ndarray, faces: np.ndarray, T: int, chunk: int = 150_000):
    """The triangle of every texel centre of a (T, T) map: (tv (T*T, 3) int32 its vertices,
    bary (T*T, 3) float32, covered (T*T,) bool). Uncovered texels get vertex 0 and weights 0.
    The procedural head's rasterisation (synthetic_capture.head.mesh.texel_faces)."""
    face, bary = texel_faces(uv, faces, T, chunk)
    covered = face >= 0
    tv = np.zeros((T * T, 3), np.int32)
    tv[covered] = faces[face[covered]]
    return tv, bary, covered


def locate_uv(uv: np.ndarray, faces: np.ndarray, points: np.ndarray, k: int = 24):
    """The triangle containing each UV point (N, 2): (face (N,) int64, -1 where none,
    bary (N, 3) float64). Searches the k triangles with the nearest UV centroids."""
    from scipy.spatial import cKDTree
    pts = np.atleast_2d(np.asarray(points, np.float64))
    tri = uv[faces]
    k = min(k, len(faces))
    _, cand = cKDTree(tri.mean(1)).query(pts, k=k)
    cand = cand.reshape(len(pts), k)
    out_f = np.full(len(pts), -1, np.int64)
    out_b = np.zeros((len(pts), 3))
    for j in range(k):
        todo = out_f < 0
        if not todo.any():
            break
        f = cand[todo, j]
        bc = barycentric(tri[f], pts[todo])
        ok = np.all(bc >= -1e-9, axis=1)
        idx = np.flatnonzero(todo)[ok]
        out_f[idx] = f[ok]
        out_b[idx] = np.clip(bc[ok], 0.0, 1.0)
    found = out_f >= 0
    out_b[found] /= out_b[found].sum(1, keepdims=True)
    return out_f, out_b


def bilinear(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup of a (T, T[, C]) UV map at UV points (N, 2) -> (N[, C]) float64 (edge
    texels extend to the border)."""
    T = img.shape[0]
    x = np.clip(uv[:, 0] * T - 0.5, 0, T - 1.000001)
    y = np.clip(uv[:, 1] * T - 0.5, 0, T - 1.000001)
    i, j = y.astype(np.int64), x.astype(np.int64)
    a, b = y - i, x - j
    im = np.asarray(img, np.float64)
    if im.ndim == 3:
        a, b = a[:, None], b[:, None]
    return ((im[i, j] * (1 - b) + im[i, j + 1] * b) * (1 - a)
            + (im[i + 1, j] * (1 - b) + im[i + 1, j + 1] * b) * a)


def fill_uncovered(values: np.ndarray, covered: np.ndarray, T: int) -> np.ndarray:
    """values (T*T, C) with each uncovered texel set to its nearest covered texel's (so a
    texture filtered across an island's border sees the island's colour, not black)."""
    from scipy.ndimage import distance_transform_edt
    if covered.all():
        return values
    _, (ri, ci) = distance_transform_edt(~covered.reshape(T, T), return_indices=True)
    return values.reshape(T, T, -1)[ri, ci].reshape(values.shape)
