"""A vectorised z-buffer triangle rasteriser in numpy, sampling at pixel centres.

Coordinates: pixel (row i, column j) has its centre at ``(x, y) = (j, i)`` (OpenCV pixel
centres, x right, y down). A pixel is covered when its centre lies inside the triangle or on its
boundary (so shared edges leave no cracks); where several triangles cover it the smallest
interpolated depth wins.

Two uses:

- a mesh into a camera: ``xy = cam.project(V)``, ``depth = cam.depth(V)``; pass
  ``perspective=True`` for perspective-correct barycentrics (depth is then interpolated as 1/z);
- a mesh into UV space, a (T, T) map whose row 0 is v = 0 (no flip; Mitsuba's bitmap
  convention): texel (i, j) has its centre at ``u = (j + 0.5) / T``, ``v = (i + 0.5) / T``, so
  ``xy = uv_to_pixels(uv, T)`` (= ``uv * T - 0.5``) and ``depth = 0``.

Triangles are grouped by the power-of-two size class of their pixel bounding box; each class is
evaluated as one array of candidate pixels (in chunks), so there is no Python loop per triangle.
"""

from __future__ import annotations

import numpy as np

from facedetail.errors import InputError


def uv_to_pixels(uv, size: int) -> np.ndarray:
    """UV (V, 2) in [0, 1] -> pixel coordinates (V, 2) of a (size, size) map with row 0 at v = 0."""
    return np.asarray(uv, np.float64) * size - 0.5


def _check(xy, depth, faces, width, height, perspective):
    xy = np.asarray(xy, np.float64)
    depth = np.broadcast_to(np.asarray(depth, np.float64), (len(xy),)) if np.ndim(depth) == 0 \
        else np.asarray(depth, np.float64)
    faces = np.asarray(faces)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise InputError(None, "xy", f"expected (V, 2) pixel coordinates, got {xy.shape}")
    if depth.shape != (len(xy),):
        raise InputError(None, "depth", f"expected ({len(xy)},) depths, got {depth.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
        raise InputError(None, "faces", f"expected (F, 3) integer indices, got {faces.shape} "
                                        f"{faces.dtype}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(xy)):
        raise InputError(None, "faces", f"vertex indices must lie in [0, {len(xy)})")
    if int(width) < 1 or int(height) < 1:
        raise InputError(None, "width/height", f"expected a positive size, got {width}x{height}")
    used = np.zeros(len(xy), bool)
    used[faces.ravel()] = True
    if not (np.all(np.isfinite(xy[used])) and np.all(np.isfinite(depth[used]))):
        raise InputError(None, "xy/depth", "vertices used by faces must be finite")
    if perspective and np.any(depth[used] <= 0):
        raise InputError(None, "depth", "perspective=True needs positive camera depths")
    return xy, depth, faces.astype(np.int64)


def rasterize(xy, depth, faces, width: int, height: int, *, perspective: bool = False,
              chunk_pixels: int = 1 << 20, eps: float = 1e-9):
    """Rasterise triangles with a z-buffer.

    xy : (V, 2) float64 pixel coordinates (OpenCV pixel centres); depth : (V,) float64 (smaller
    is nearer; a scalar for all); faces : (F, 3) int; width, height : image size;
    perspective : interpolate 1/depth and correct the barycentrics (camera projections);
    chunk_pixels : candidate pixels evaluated at once (memory bound); eps : edge tolerance in
    barycentric units.
    Returns face_id : (H, W) int32, -1 where empty; bary : (H, W, 3) float32, weights of the
    face's three vertices (0 where empty).
    """
    xy, depth, faces = _check(xy, depth, faces, width, height, perspective)
    W, H = int(width), int(height)
    zbuf = np.full(H * W, np.inf)
    fid = np.full(H * W, -1, np.int32)
    bary = np.zeros((H * W, 3), np.float32)
    claim = np.full(H * W, -1, np.int64)
    if not len(faces):
        return fid.reshape(H, W), bary.reshape(H, W, 3)

    a, b, c = (xy[faces[:, k]] for k in range(3))
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    tri = np.stack([a, b, c], axis=1)
    lo = np.ceil(tri.min(axis=1) - 1e-9).astype(np.int64)
    hi = np.floor(tri.max(axis=1) + 1e-9).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [W - 1, H - 1])
    size = hi - lo + 1
    keep = np.flatnonzero((np.abs(area2) > 1e-12) & np.all(size > 0, axis=1))
    # Barycentric weights are affine in the pixel offset o from the box corner `lo`:
    # w_k = e_k + gx_k o_x + gy_k o_y (edge functions divided by twice the signed area).
    inv = np.zeros_like(area2)
    inv[keep] = 1.0 / area2[keep]
    lox, loy = lo[:, 0].astype(np.float64), lo[:, 1].astype(np.float64)

    def edge(P, Q):   # weight of the vertex opposite the edge P -> Q
        gx = -(Q[:, 1] - P[:, 1]) * inv
        gy = (Q[:, 0] - P[:, 0]) * inv
        return gx * (lox - P[:, 0]) + gy * (loy - P[:, 1]), gx, gy

    e0, gx0, gy0 = edge(b, c)
    e1, gx1, gy1 = edge(c, a)
    cls = np.ceil(np.log2(np.maximum(size[keep], 1))).astype(np.int64)  # (K, 2) size classes
    order = np.lexsort((cls[:, 1], cls[:, 0]))
    keep, cls = keep[order], cls[order]
    bounds = np.flatnonzero(np.any(np.diff(cls, axis=0) != 0, axis=1)) + 1
    zdata = 1.0 / depth if perspective else depth

    for group in np.split(np.arange(len(keep)), bounds):
        sw, sh = 1 << int(cls[group[0], 0]), 1 << int(cls[group[0], 1])
        per_chunk = max(1, chunk_pixels // (sw * sh))
        oy, ox = np.mgrid[0:sh, 0:sw].astype(np.float64)
        for s in range(0, len(group), per_chunk):
            f = keep[group[s:s + per_chunk]]
            col = lambda v: v[f][:, None, None]          # noqa: E731
            w0 = col(e0) + col(gx0) * ox + col(gy0) * oy  # (n, sh, sw)
            w1 = col(e1) + col(gx1) * ox + col(gy1) * oy
            inside = (w0 >= -eps) & (w1 >= -eps) & (w0 + w1 <= 1.0 + eps)
            inside &= (ox < col(size[:, 0])) & (oy < col(size[:, 1]))
            n_i, r_i, c_i = np.nonzero(inside)
            if not len(n_i):
                continue
            wa, wb = w0[n_i, r_i, c_i], w1[n_i, r_i, c_i]
            wts = np.stack([wa, wb, 1.0 - wa - wb], axis=1)
            ff = f[n_i]
            zv = zdata[faces[ff]]                                     # (K, 3)
            z = (wts * zv).sum(axis=1)
            if perspective:
                wts = wts * zv / z[:, None]   # perspective-correct weights
                z = 1.0 / z
            pix = (lo[ff, 1] + r_i) * W + lo[ff, 0] + c_i
            # z-test without sorting: lower the buffer, then the candidates that equal the new
            # minimum win; among equal depths the last candidate index wins (deterministic).
            np.minimum.at(zbuf, pix, z)
            win = np.flatnonzero(z <= zbuf[pix])
            claim[pix[win]] = -1
            np.maximum.at(claim, pix[win], win)
            win = win[claim[pix[win]] == win]
            p = pix[win]
            fid[p] = ff[win]
            bary[p] = wts[win]
    return fid.reshape(H, W), bary.reshape(H, W, 3)


def interpolate(face_id, bary, faces, attr):
    """Interpolate per-vertex attributes over the rasterised image.

    face_id : (H, W) int, -1 where empty; bary : (H, W, 3); faces : (F, 3) int;
    attr : (V, C) or (V,) -> values : (H, W, C) (float64 for float64 attributes, else float32;
    0 where empty), mask : (H, W) bool covered pixels.
    """
    face_id = np.asarray(face_id)
    bary = np.asarray(bary)
    faces = np.asarray(faces)
    attr = np.asarray(attr)
    if bary.shape != face_id.shape + (3,):
        raise InputError(None, "bary", f"expected {face_id.shape + (3,)}, got {bary.shape}")
    if attr.ndim == 1:
        attr = attr[:, None]
    if attr.ndim != 2:
        raise InputError(None, "attr", f"expected (V, C) per-vertex values, got {attr.shape}")
    if face_id.size and face_id.max() >= len(faces):
        raise InputError(None, "face_id", f"face ids must be < {len(faces)}")
    mask = face_id >= 0
    dtype = np.float64 if attr.dtype == np.float64 else np.float32
    out = np.zeros(face_id.shape + (attr.shape[1],), dtype)
    f = faces[face_id[mask]]
    if f.size and f.max() >= len(attr):
        raise InputError(None, "attr", f"faces index {f.max() + 1} vertices, attr has {len(attr)}")
    w = bary[mask].astype(np.float64)
    a = attr.astype(np.float64)
    out[mask] = (w[:, 0, None] * a[f[:, 0]] + w[:, 1, None] * a[f[:, 1]]
                 + w[:, 2, None] * a[f[:, 2]])
    return out, mask
