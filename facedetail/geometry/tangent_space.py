"""Tangent-space normal maps in the frame of Mitsuba's ``normalmap`` BSDF (docs/design.md §7).

Mitsuba reads a normal-map texel (x, y, z) = 2 tex - 1 in the surface's shading frame
(s, t, n), where, for a triangle mesh with UVs:

- n is the interpolated vertex normal, normalised (``sh_frame.n``);
- dp/du of the triangle, from its positions p0..p2 and UVs uv0..uv2::

      duv0 = uv1 - uv0, duv1 = uv2 - uv0, dp0 = p1 - p0, dp1 = p2 - p0
      det = duv0.x duv1.y - duv0.y duv1.x,   dp/du = (duv1.y dp0 - duv0.y dp1) / det

- s = normalize(dp/du - n (n . dp/du)) (Gram–Schmidt), t = n x s.

A world normal N is stored as (N.s, N.t, N.n); the world normal of a texel value is
x s + y t + z n. Files hold ``(n + 1) / 2`` and must be loaded with ``raw: True`` (not sRGB).

The vertex normals must be the ones the renderer uses. Mitsuba recomputes them for a PLY without
normals, weighting each face's normal by its corner angle (Thürmer & Wüthrich 1998); that is the
default here (:func:`angle_weighted_vertex_normals`). Pass ``vertex_normals=`` when the PLY
carries its own.

UV maps: row 0 at v = 0, texel (i, j) centre at u = (j + 0.5) / T, v = (i + 0.5) / T; the mesh
is rasterised into UV space by :mod:`facedetail.geometry.raster`.
"""

from __future__ import annotations

import numpy as np

from facedetail.errors import InputError
from facedetail.geometry.raster import interpolate, rasterize, uv_to_pixels
from facedetail.geometry.vectors import unit

_FLAT = np.array([0.0, 0.0, 1.0], np.float32)


def _unit(v):
    return unit(v, 1e-300)


def angle_weighted_vertex_normals(vertices, faces) -> np.ndarray:
    """Unit vertex normals, each face's unit normal weighted by its angle at the vertex (as Mitsuba
    recomputes them). vertices : (V, 3) float64; faces : (F, 3) int -> (V, 3) float64."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    p = v[f]  # (F, 3, 3)
    fn = _unit(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
    n = np.zeros_like(v)
    for k in range(3):
        e1 = _unit(p[:, (k + 1) % 3] - p[:, k])
        e2 = _unit(p[:, (k + 2) % 3] - p[:, k])
        angle = np.arccos(np.clip(np.sum(e1 * e2, axis=1), -1.0, 1.0))
        np.add.at(n, f[:, k], fn * angle[:, None])
    return _unit(n)


def face_dp_du(vertices, faces, uv) -> np.ndarray:
    """dp/du per triangle, as Mitsuba computes it from positions and UVs. -> (F, 3) float64
    (zero for triangles with a degenerate UV image, which cover no texel)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    t = np.asarray(uv, np.float64)
    dp0, dp1 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    duv0, duv1 = t[f[:, 1]] - t[f[:, 0]], t[f[:, 2]] - t[f[:, 0]]
    det = duv0[:, 0] * duv1[:, 1] - duv0[:, 1] * duv1[:, 0]
    inv = np.where(np.abs(det) > 1e-300, 1.0 / np.where(det == 0, 1.0, det), 0.0)
    return (duv1[:, 1, None] * dp0 - duv0[:, 1, None] * dp1) * inv[:, None]


def _frame_blocks(mesh, size, vertex_normals, rows=256):
    """Yield (row slice, frames (h, T, 3, 3) float64 rows s, t, n, covered (h, T) bool) over
    blocks of map rows, so that a 2048^2 map never holds every frame at once."""
    if mesh.uv is None:
        raise InputError(None, "mesh.uv", "the mesh needs UVs for a tangent frame")
    T = int(size)
    vn = angle_weighted_vertex_normals(mesh.vertices, mesh.faces) if vertex_normals is None \
        else np.asarray(vertex_normals, np.float64)
    if vn.shape != np.shape(mesh.vertices):
        raise InputError(None, "vertex_normals", f"expected {np.shape(mesh.vertices)}, got {vn.shape}")
    face_id, bary = rasterize(uv_to_pixels(mesh.uv, T), np.zeros(len(mesh.uv)), mesh.faces, T, T)
    dpdu_face = face_dp_du(mesh.vertices, mesh.faces, mesh.uv)
    for r0 in range(0, T, rows):
        sl = slice(r0, min(T, r0 + rows))
        n, covered = interpolate(face_id[sl], bary[sl], mesh.faces, vn)
        n = _unit(np.asarray(n, np.float64))  # Mitsuba normalises the interpolated normal
        dpdu = dpdu_face[np.maximum(face_id[sl], 0)]
        s = _unit(dpdu - n * np.sum(n * dpdu, axis=-1, keepdims=True))  # Gram-Schmidt
        frames = np.stack([s, np.cross(n, s), n], axis=-2)  # t = n x s
        frames[~covered] = np.eye(3)
        yield sl, frames, covered


def uv_shading_frames(mesh, size, *, vertex_normals=None):
    """The shading frame at every texel of a (size, size) UV map.

    mesh : TriMesh with uv; vertex_normals : optional (V, 3) (default: angle weighted).
    -> (frames (T, T, 3, 3) float64 with rows s, t, n (identity where uncovered); covered (T, T)
    bool texels on the mesh).
    """
    T = int(size)
    frames = np.empty((T, T, 3, 3))
    covered = np.empty((T, T), bool)
    for sl, f, c in _frame_blocks(mesh, T, vertex_normals):
        frames[sl], covered[sl] = f, c
    return frames, covered


def _check_map(normals_uv, mask, field):
    a = np.asarray(normals_uv)
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] != a.shape[1]:
        raise InputError(None, field, f"expected a (T, T, 3) UV map, got {a.shape}")
    if mask is None:
        mask = np.ones(a.shape[:2], bool)
    mask = np.asarray(mask, bool)
    if mask.shape != a.shape[:2]:
        raise InputError(None, "mask", f"expected {a.shape[:2]} like the map, got {mask.shape}")
    return a, mask


def _change_frame(maps, mesh, mask, vertex_normals, to_tangent, fill):
    out = np.empty(maps.shape, np.float32)
    valid = np.empty(mask.shape, bool)
    for sl, frames, covered in _frame_blocks(mesh, maps.shape[0], vertex_normals):
        x = maps[sl].astype(np.float64)
        if to_tangent:  # (N.s, N.t, N.n)
            out[sl] = np.einsum("ijab,ijb->ija", frames, x)
        else:  # x s + y t + z n
            out[sl] = np.einsum("ijab,ija->ijb", frames, x)
        valid[sl] = covered & mask[sl]
    out[~valid] = fill
    return out, valid


def world_to_tangent_normal_map(normals_uv, mesh, mask=None, *, vertex_normals=None, return_mask=False):
    """World-space normals in UV space -> tangent-space normals (x, y, z) in (s, t, n).

    normals_uv : (T, T, 3) world unit normals; mesh : TriMesh with uv (the mesh that will carry
    the map); mask : (T, T) bool valid texels. Returns (T, T, 3) float32; texels not covered by
    the mesh or outside mask are (0, 0, 1), the flat normal. return_mask=True also returns the
    (T, T) bool valid texels.
    """
    N, mask = _check_map(normals_uv, mask, "normals_uv")
    out, valid = _change_frame(N, mesh, mask, vertex_normals, True, _FLAT)
    return (out, valid) if return_mask else out


def tangent_to_world_normal_map(tangent_uv, mesh, mask=None, *, vertex_normals=None, return_mask=False):
    """Inverse of :func:`world_to_tangent_normal_map`: x s + y t + z n per texel.
    tangent_uv : (T, T, 3) -> (T, T, 3) float32 world normals ((0, 0, 0) where invalid; use
    return_mask=True for the (T, T) bool valid texels)."""
    X, mask = _check_map(tangent_uv, mask, "tangent_uv")
    out, valid = _change_frame(X, mesh, mask, vertex_normals, False, 0.0)
    return (out, valid) if return_mask else out


def encode_tangent_normals(tangent, dtype=np.uint8) -> np.ndarray:
    """(n + 1) / 2 for a file. tangent : (T, T, 3) in [-1, 1]; dtype uint8 / uint16 (scaled and
    rounded, for PNG) or float32 (for EXR / a Mitsuba bitmap). -> (T, T, 3) of dtype."""
    enc = np.clip((np.asarray(tangent, np.float64) + 1.0) / 2.0, 0.0, 1.0)
    dtype = np.dtype(dtype)
    if dtype.kind == "u":
        return np.round(enc * np.iinfo(dtype).max).astype(dtype)
    return enc.astype(dtype)


def decode_tangent_normals(encoded) -> np.ndarray:
    """normalize(2 tex - 1), as the normalmap BSDF reads a texel. encoded : (T, T, 3) uint8 / uint16
    or float in [0, 1] -> (T, T, 3) float32 unit vectors."""
    e = np.asarray(encoded)
    x = e / np.iinfo(e.dtype).max if e.dtype.kind == "u" else e.astype(np.float64)
    return _unit(2.0 * x - 1.0).astype(np.float32)
