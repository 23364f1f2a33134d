"""Feature-based image warping of Beier and Neely (thesis ref. [1]; used in 3.3 and 4.2).

Pixel coordinates are (x, y) = (column, row) with pixel centres at integers, as in
``cv2.remap``. A line is a pair of endpoints ``(P, Q)``; a set of L lines is ``(L, 2, 2)``
float64 ``[line, endpoint P/Q, x/y]``. For a destination pixel X and the i-th line pair
(P_i Q_i in the destination, P'_i Q'_i in the source), Beier–Neely's field morphing is::

    u = (X - P).(Q - P) / |Q - P|^2,     v = (X - P).perp(Q - P) / |Q - P|
    X'_i = P' + u (Q' - P') + v perp(Q' - P') / |Q' - P'|
    weight_i = (|Q - P|^p / (a + dist_i))^b,   dist_i = distance from X to the segment P Q
    X' = X + sum_i weight_i (X'_i - X) / sum_i weight_i

with perp(x, y) = (-y, x). Each line alone maps by a rotation and translation plus a stretch
along the line (v, the distance from the line, is kept in pixels), so lines related by one
rigid motion give exactly that motion; a uniform scale of all lines does not give a scaling.
The displacement is formed as::

    X'_i - X = (P' - P) + u ((Q' - P') - (Q - P)) + v (perp(Q' - P')/|Q' - P'| - perp(Q - P)/|Q - P|)

which is exactly 0 for identical lines (an exact identity map). With ``a = 0`` a pixel on a
line maps exactly onto the corresponding source point (its weight is infinite); with a > 0 that
holds only approximately, trading exactness for smoothness, as in the paper.
"""

from __future__ import annotations

import cv2
import numpy as np

from facedetail.errors import InputError

# Feature lines between the markers of synthetic_capture.head.MARKER_IDS ("_l" = subject's left).
MARKER_LINE_PAIRS: tuple[tuple[str, str], ...] = (
    # forehead
    ("forehead_l", "forehead_c"), ("forehead_c", "forehead_r"), ("forehead_c", "glabella"),
    # brows and the glabella between them
    ("brow_inner_l", "brow_outer_l"), ("brow_inner_r", "brow_outer_r"),
    ("glabella", "brow_inner_l"), ("glabella", "brow_inner_r"),
    ("forehead_l", "brow_outer_l"), ("forehead_r", "brow_outer_r"),
    # eyes (corner to corner) and temples (brow to eye)
    ("eye_outer_l", "eye_inner_l"), ("eye_inner_r", "eye_outer_r"),
    ("brow_outer_l", "eye_outer_l"), ("brow_outer_r", "eye_outer_r"),
    # nose: bridge, tip to wings
    ("glabella", "nose_tip"), ("nose_tip", "nose_wing_l"), ("nose_tip", "nose_wing_r"),
    # cheeks
    ("eye_outer_l", "cheekbone_l"), ("eye_outer_r", "cheekbone_r"),
    ("cheekbone_l", "cheek_l"), ("cheekbone_r", "cheek_r"),
    ("nose_wing_l", "mouth_corner_l"), ("nose_wing_r", "mouth_corner_r"),  # nasolabial folds
    ("cheek_l", "mouth_corner_l"), ("cheek_r", "mouth_corner_r"),
    # mouth
    ("mouth_corner_l", "lip_upper"), ("lip_upper", "mouth_corner_r"),
    ("mouth_corner_l", "lip_lower"), ("lip_lower", "mouth_corner_r"), ("nose_tip", "lip_upper"),
    # chin and jaw
    ("lip_lower", "chin"), ("chin", "jaw_l"), ("chin", "jaw_r"), ("cheek_l", "jaw_l"), ("cheek_r", "jaw_r"),
)


def marker_line_indices(marker_ids, pairs=MARKER_LINE_PAIRS, found=None) -> np.ndarray:
    """Turn id pairs into index pairs. marker_ids : sequence of M ids; pairs : (L,) of (id, id);
    found : optional (M,) bool, lines touching a marker not found are left out. -> (L', 2) int64."""
    index = {name: k for k, name in enumerate(marker_ids)}
    missing = sorted({n for pair in pairs for n in pair if n not in index})
    if missing:
        raise InputError(None, "warp.marker_ids", f"line endpoints not among the marker ids: {missing}")
    out = np.array([[index[a], index[b]] for a, b in pairs], dtype=np.int64).reshape(-1, 2)
    if found is not None:
        found = np.asarray(found, bool)
        if found.shape != (len(index),):
            raise InputError(None, "warp.found", f"expected ({len(index)},) bool, got {found.shape}")
        out = out[found[out].all(axis=1)]
    return out


def marker_lines(points, pairs) -> np.ndarray:
    """Feature lines from marker pixel positions. points : (M, 2) float (x, y) px; pairs : (L, 2)
    int indices into points -> (L, 2, 2) float64."""
    points = np.asarray(points, dtype=np.float64)
    pairs = np.asarray(pairs)
    if pairs.size == 0:
        pairs = pairs.astype(np.int64).reshape(0, 2)
    if points.ndim != 2 or points.shape[1] != 2:
        raise InputError(None, "warp.points", f"expected (M, 2) pixel positions, got {points.shape}")
    if pairs.ndim != 2 or pairs.shape[1] != 2 or not np.issubdtype(pairs.dtype, np.integer):
        raise InputError(None, "warp.pairs", f"expected (L, 2) integer indices, got {pairs.shape} {pairs.dtype}")
    if pairs.size and (pairs.min() < 0 or pairs.max() >= len(points)):
        raise InputError(None, "warp.pairs",
                         f"indices must lie in [0, {len(points)}), got [{pairs.min()}, {pairs.max()}]")
    return points[pairs]


def _check_lines(lines, field, n=None):
    lines = np.asarray(lines, dtype=np.float64)
    if lines.ndim != 3 or lines.shape[1:] != (2, 2) or lines.shape[0] < 1:
        raise InputError(None, field, f"expected (L, 2, 2) line endpoints with L >= 1, got {lines.shape}")
    if n is not None and lines.shape[0] != n:
        raise InputError(None, field, f"expected {n} lines like src_lines, got {lines.shape[0]}")
    if not np.isfinite(lines).all():
        raise InputError(None, field, "contains NaN or infinity")
    length = np.linalg.norm(lines[:, 1] - lines[:, 0], axis=1)
    if length.min() <= 1e-9:
        raise InputError(None, field, f"line {int(np.argmin(length))} has zero length")
    return lines


def _perp(v):
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def beier_neely_points(src_lines, dst_lines, points, *, a=1.0, b=2.0, p=0.5) -> np.ndarray:
    """Where each destination point samples the source. points : (N, 2) float64 (x, y) px in the
    destination -> (N, 2) float64 source positions. Lines : (L, 2, 2), see the module docstring."""
    src = _check_lines(src_lines, "warp.src_lines")
    dst = _check_lines(dst_lines, "warp.dst_lines", src.shape[0])
    if not (np.isfinite([a, b, p]).all() and a >= 0):
        raise InputError(None, "warp.a/b/p", f"expected finite values with a >= 0, got a={a}, b={b}, p={p}")
    X = np.asarray(points, dtype=np.float64)
    x, y = X[:, 0].copy(), X[:, 1].copy()      # apart: 1-D arrays, 2x faster than (N, 2)
    dx, dy, w_sum = np.zeros_like(x), np.zeros_like(x), np.zeros_like(x)
    on_dx, on_dy, on_count = (np.zeros_like(x) for _ in range(3)) if a == 0 else (None,) * 3
    for (P, Q), (Ps, Qs) in zip(dst, src):  # loop over lines, vectorised over points
        e, es = Q - P, Qs - Ps
        length, length_s = np.hypot(*e), np.hypot(*es)
        n, n_s = _perp(e) / length, _perp(es) / length_s
        px, py = x - P[0], y - P[1]
        u = (px * e[0] + py * e[1]) / (length * length)
        v = px * n[0] + py * n[1]
        # X'_i - X = (Ps - P) + u (es - e) + v (n_s - n)
        ddx = (Ps[0] - P[0]) + u * (es[0] - e[0]) + v * (n_s[0] - n[0])
        ddy = (Ps[1] - P[1]) + u * (es[1] - e[1]) + v * (n_s[1] - n[1])
        dist = np.abs(v)                       # beside the segment, else to its nearer end
        before, after = u < 0, u > 1
        dist[before] = np.hypot(px[before], py[before])
        dist[after] = np.hypot(x[after] - Q[0], y[after] - Q[1])
        if a == 0:
            on = dist == 0
            on_dx[on] += ddx[on]
            on_dy[on] += ddy[on]
            on_count[on] += 1
            weight = np.where(on, 0.0, (length**p / np.where(on, 1.0, dist)) ** b)
        else:
            weight = (length**p / (a + dist)) ** b
        dx += weight * ddx
        dy += weight * ddy
        w_sum += weight
    w = np.where(w_sum > 0, w_sum, 1.0)
    out = np.column_stack([x + dx / w, y + dy / w])
    if a == 0:
        hit = on_count > 0
        out[hit, 0] = x[hit] + on_dx[hit] / on_count[hit]
        out[hit, 1] = y[hit] + on_dy[hit] / on_count[hit]
    return out


def beier_neely_map(src_lines, dst_lines, shape, *, a=1.0, b=2.0, p=0.5, where=None,
                    chunk=1 << 17):
    """Beier–Neely backward map for cv2.remap. shape : (H, W) of the destination. Returns
    (map_x, map_y), each (H, W) float32: destination pixel (row i, col j) samples the source at
    (map_x[i, j], map_y[i, j]). Lines as in the module docstring (destination and source).
    where : optional (H, W) bool, the destination pixels wanted; elsewhere the map is -1 (outside
    any image, so warp_image marks those pixels invalid) and costs nothing."""
    if len(shape) != 2 or min(shape) < 1:
        raise InputError(None, "warp.shape", f"expected (H, W) with H, W >= 1, got {tuple(shape)}")
    H, W = int(shape[0]), int(shape[1])
    if where is not None and np.shape(where) != (H, W):
        raise InputError(None, "warp.where", f"expected ({H}, {W}) bool, got {np.shape(where)}")
    wanted = np.flatnonzero(np.ones(H * W, bool) if where is None else np.asarray(where, bool))
    map_x = np.full(H * W, -1.0, np.float32)
    map_y = np.full(H * W, -1.0, np.float32)
    for k in range(0, len(wanted), chunk):
        idx = wanted[k:k + chunk]
        pts = beier_neely_points(src_lines, dst_lines,
                                 np.column_stack([idx % W, idx // W]).astype(np.float64),
                                 a=a, b=b, p=p)
        map_x[idx], map_y[idx] = pts[:, 0], pts[:, 1]
    return map_x.reshape(H, W), map_y.reshape(H, W)


def marker_alignment_map(marker_ids, px_exp, found_exp, px_neu, found_neu, shape, where=None):
    """The thesis's alignment of an expression to the neutral (3.3): the Beier–Neely backward
    map driven by the MARKER_LINE_PAIRS lines whose two markers both images have.

    marker_ids : (M,) ids; px_exp, px_neu : (M, 2) the markers in the expression's and the
    neutral's center image; found_exp, found_neu : (M,) bool; shape : (H, W) of the neutral's
    image; where : as beier_neely_map. Returns (map_x, map_y), each (H, W) float32 (neutral
    pixel -> expression pixel), or None when no line is shared.
    """
    ids = list(marker_ids)
    fe, fn = np.asarray(found_exp, bool), np.asarray(found_neu, bool)
    pairs = np.array([(ids.index(a), ids.index(b)) for a, b in MARKER_LINE_PAIRS
                      if a in ids and b in ids], dtype=np.int64).reshape(-1, 2)
    pairs = pairs[fe[pairs].all(axis=1) & fn[pairs].all(axis=1)]
    if len(pairs) == 0:
        return None
    return beier_neely_map(marker_lines(px_exp, pairs), marker_lines(px_neu, pairs), shape,
                           where=where)


def warp_image(image, map_x, map_y, mask=None):
    """Sample ``image`` at the map (bilinear, cv2.remap). image : (H0, W0) or (H0, W0, C), any
    dtype cv2.remap takes; map_x, map_y : (H, W) float32; mask : optional (H0, W0) bool of valid
    source pixels. Returns (warped (H, W[, C]) same dtype, 0 where invalid; valid (H, W) bool):
    valid where the sample lies inside the source and all its bilinear neighbours are in mask."""
    image = np.asarray(image)
    map_x = np.asarray(map_x, np.float32)
    map_y = np.asarray(map_y, np.float32)
    if map_x.ndim != 2 or map_x.shape != map_y.shape:
        raise InputError(None, "warp.map", f"expected two (H, W) maps of one shape, got {map_x.shape}, {map_y.shape}")
    if image.ndim not in (2, 3):
        raise InputError(None, "warp.image", f"expected (H, W) or (H, W, C), got {image.shape}")
    H0, W0 = image.shape[:2]
    warped = cv2.remap(image, map_x, map_y, interpolation=cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if warped.ndim < image.ndim:
        warped = warped[..., None]
    valid = (map_x >= 0) & (map_x <= W0 - 1) & (map_y >= 0) & (map_y <= H0 - 1)
    if mask is not None:
        mask = np.asarray(mask, bool)
        if mask.shape != (H0, W0):
            raise InputError(None, "warp.mask", f"expected ({H0}, {W0}) like the image, got {mask.shape}")
        x0 = np.clip(np.floor(map_x), 0, W0 - 1).astype(np.intp)
        y0 = np.clip(np.floor(map_y), 0, H0 - 1).astype(np.intp)
        x1, y1 = np.minimum(x0 + 1, W0 - 1), np.minimum(y0 + 1, H0 - 1)
        valid &= mask[y0, x0] & mask[y0, x1] & mask[y1, x0] & mask[y1, x1]
    warped[~valid] = 0
    return warped, valid
