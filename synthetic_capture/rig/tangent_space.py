"""World-space UV normal maps -> the tangent-space texels of Mitsuba's ``normalmap`` BSDF.

The ``normalmap`` BSDF reads a texel (x, y, z) = 2 · value − 1 in the mesh's shading frame
(DESIGN.md §7): n the interpolated vertex normal, s the UV tangent dp/du made orthogonal to n,
t = n × s. For a triangle with edges dp1 = p1 − p0, dp2 = p2 − p0 and UV edges duv1, duv2:

    dp/du = (duv2.v · dp1 − duv1.v · dp2) / (duv1.u · duv2.v − duv1.v · duv2.u)

so a world normal w becomes (w·s, w·t, w·n), stored as (· + 1) / 2.
"""

from __future__ import annotations

import numpy as np

from .uv_raster import interpolate, rasterise_uv

FLAT = np.array([0.5, 0.5, 1.0], np.float32)


def triangle_dp_du(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """World-space dp/du of every triangle, (F, 3) float64 (0 for a degenerate UV triangle)."""
    v = np.asarray(vertices, np.float64)
    t = np.asarray(uv, np.float64)
    f = np.asarray(faces, np.int64)
    dp1, dp2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    duv1, duv2 = t[f[:, 1]] - t[f[:, 0]], t[f[:, 2]] - t[f[:, 0]]
    det = duv1[:, 0] * duv2[:, 1] - duv1[:, 1] * duv2[:, 0]
    inv = np.where(np.abs(det) > 1e-20, 1.0 / np.where(det == 0, 1.0, det), 0.0)
    return (duv2[:, 1, None] * dp1 - duv1[:, 1, None] * dp2) * inv[:, None]


def shading_frames(vertices, faces, uv, normals, size: int):
    """Per texel the shading frame (s, t, n), each (T, T, 3) float64, and the covered mask."""
    face_id, bary = rasterise_uv(uv, faces, size)
    covered = face_id >= 0
    n = interpolate(np.asarray(normals, np.float64), faces, face_id, bary)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    dpdu = np.zeros_like(n)
    dpdu[covered] = triangle_dp_du(vertices, faces, uv)[face_id[covered]]
    s = dpdu - n * (dpdu * n).sum(-1, keepdims=True)
    s_len = np.linalg.norm(s, axis=-1, keepdims=True)
    valid = covered & (s_len[..., 0] > 1e-12)
    s /= np.maximum(s_len, 1e-12)
    t = np.cross(n, s)
    return s, t, n, valid


def world_to_tangent(world_normals: np.ndarray, mask: np.ndarray, vertices: np.ndarray,
                     faces: np.ndarray, uv: np.ndarray, normals: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Encode a world-space UV normal map for ``normalmap`` on this mesh.

    world_normals : (T, T, 3) unit world normals in UV space (row 0 is v = 0); mask : (T, T)
    bool, texels that hold a normal; vertices (V, 3), faces (F, 3), uv (V, 2), normals (V, 3):
    the mesh the map will be rendered on (its vertex normals as given to the renderer).
    Returns the encoded map (T, T, 3) float32 in [0, 1] (flat (0.5, 0.5, 1) where invalid) and
    the valid mask (T, T) bool (mask and covered by a triangle with a UV tangent).
    """
    size = world_normals.shape[0]
    if world_normals.shape != (size, size, 3) or mask.shape != (size, size):
        raise ValueError(f"world_to_tangent: expected a square (T, T, 3) map and (T, T) mask, "
                         f"got {world_normals.shape} and {mask.shape}")
    s, t, n, valid = shading_frames(vertices, faces, uv, normals, size)
    valid &= np.asarray(mask, bool)
    w = np.asarray(world_normals, np.float64)
    local = np.stack([(w * s).sum(-1), (w * t).sum(-1), (w * n).sum(-1)], axis=-1)
    local /= np.maximum(np.linalg.norm(local, axis=-1, keepdims=True), 1e-12)
    enc = np.where(valid[..., None], (local + 1.0) * 0.5, FLAT)
    return enc.astype(np.float32), valid
