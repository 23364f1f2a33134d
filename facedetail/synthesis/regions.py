"""The 8 face sub-regions of thesis 4.2 and the gradual blending across their boundaries.

The thesis synthesises each of 8 sub-regions with its own blend weights (its Fig. 17, not in the
text) and blends pixels across a boundary as ``P = w P^i + (1 - w) P^j`` with w going from 1 to 0
from region i to region j. The regions chosen here::

    forehead_l  forehead_r     forehead, split at the midline (frontalis acts per side)
    eye_l       eye_r          brow, lids and eye corners of each side
    nose                       glabella, nose bridge, tip and wings
    cheek_l     cheek_r        cheekbone, cheek, jaw of each side, up to the nasolabial fold
    mouth_chin                 lips, mouth corners and chin

(``_l`` is the subject's left, as in the marker ids.) The partition lives in UV space, which
every head shares: it is the Voronoi diagram of seed points, each the mean UV of a few markers
(``REGION_SEEDS``), a region being the union of its seeds' cells. ``REGION_MARKERS`` lists the
markers whose 3D positions drive each region's weights (4.1 solved per region); neighbouring
regions share markers.

Soft masks: with s_k the signed distance (texels) to region k's boundary, positive inside,
``a_k = clip(1/2 + s_k / R, 0, 1)`` and ``w_k = a_k / sum_j a_j``. Across a boundary between two
regions w goes linearly from 1 to 0 over R texels centred on the boundary (the thesis' ramp);
at junctions of three regions the normalisation keeps the sum at 1 (the ramps overlap there, and
the steepest gradient measured was 1.74 / R instead of 1 / R). R = 0 is the hard partition.
The maps depend on the UV layout only: compute them once, not per edit.
"""

from __future__ import annotations

import hashlib
import threading

import cv2
import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.spatial import cKDTree

from facedetail.errors import InputError

REGIONS: tuple[str, ...] = ("forehead_l", "forehead_r", "eye_l", "eye_r", "nose", "cheek_l", "cheek_r", "mouth_chin")

# Seeds of the Voronoi partition: each tuple of ids is one seed at the mean UV of those markers.
REGION_SEEDS: dict[str, tuple[tuple[str, ...], ...]] = {
    "forehead_l": (("forehead_l",), ("forehead_l", "forehead_c"), ("forehead_l", "brow_outer_l")),
    "forehead_r": (("forehead_r",), ("forehead_r", "forehead_c"), ("forehead_r", "brow_outer_r")),
    "eye_l": (("brow_inner_l",), ("brow_outer_l",), ("eye_inner_l",), ("eye_outer_l",)),
    "eye_r": (("brow_inner_r",), ("brow_outer_r",), ("eye_inner_r",), ("eye_outer_r",)),
    "nose": (("glabella",), ("nose_tip",), ("nose_wing_l",), ("nose_wing_r",), ("glabella", "nose_tip")),
    "cheek_l": (("cheekbone_l",), ("cheek_l",), ("jaw_l",)),
    "cheek_r": (("cheekbone_r",), ("cheek_r",), ("jaw_r",)),
    "mouth_chin": (("mouth_corner_l",), ("mouth_corner_r",), ("lip_upper",), ("lip_lower",), ("chin",)),
}

# Markers whose positions drive each region's blend weights (G^N and G_i^S of 4.1, per region).
REGION_MARKERS: dict[str, tuple[str, ...]] = {
    "forehead_l": ("forehead_l", "forehead_c", "glabella", "brow_inner_l", "brow_outer_l"),
    "forehead_r": ("forehead_r", "forehead_c", "glabella", "brow_inner_r", "brow_outer_r"),
    "eye_l": ("brow_inner_l", "brow_outer_l", "eye_inner_l", "eye_outer_l", "cheekbone_l"),
    "eye_r": ("brow_inner_r", "brow_outer_r", "eye_inner_r", "eye_outer_r", "cheekbone_r"),
    "nose": ("glabella", "brow_inner_l", "brow_inner_r", "nose_tip", "nose_wing_l", "nose_wing_r"),
    "cheek_l": ("cheekbone_l", "cheek_l", "nose_wing_l", "mouth_corner_l", "jaw_l"),
    "cheek_r": ("cheekbone_r", "cheek_r", "nose_wing_r", "mouth_corner_r", "jaw_r"),
    "mouth_chin": ("mouth_corner_l", "mouth_corner_r", "lip_upper", "lip_lower", "chin", "nose_tip"),
}


def _index(marker_ids):
    return {name: k for k, name in enumerate(marker_ids)}


def region_marker_indices(marker_ids, regions=REGION_MARKERS) -> dict[str, np.ndarray]:
    """region -> (k,) int64 indices into marker_ids of the markers driving it (REGION_MARKERS)."""
    index = _index(marker_ids)
    missing = sorted({n for ids in regions.values() for n in ids if n not in index})
    if missing:
        raise InputError(None, "regions.marker_ids", f"region markers not among the marker ids: {missing}")
    return {r: np.array([index[n] for n in ids], dtype=np.int64) for r, ids in regions.items()}


def _texel_uv(size):
    """(T*T, 2) UV of texel centres: texel (i, j) at u = (j + 0.5)/T, v = (i + 0.5)/T."""
    c = (np.arange(size) + 0.5) / size
    v, u = np.meshgrid(c, c, indexing="ij")
    return np.column_stack([u.ravel(), v.ravel()])


def region_labels(marker_uv, marker_ids, size, *, seeds=REGION_SEEDS) -> np.ndarray:
    """Hard partition of UV space. marker_uv : (M, 2) float64 in [0, 1] (u right, v up; row 0 of
    the map is v = 0); marker_ids : (M,) ids; size : T. -> (T, T) int64 region index into the keys
    of ``seeds`` (REGIONS order by default), the nearest seed's region."""
    uv = np.asarray(marker_uv, dtype=np.float64)
    if uv.ndim != 2 or uv.shape[1] != 2 or len(uv) != len(marker_ids) or not np.isfinite(uv).all():
        raise InputError(None, "regions.marker_uv", f"expected finite ({len(marker_ids)}, 2) UVs, got {uv.shape}")
    if int(size) < 1:
        raise InputError(None, "regions.size", f"expected T >= 1, got {size}")
    index = _index(marker_ids)
    missing = sorted({n for defs in seeds.values() for ids in defs for n in ids if n not in index})
    if missing:
        raise InputError(None, "regions.marker_ids", f"seed markers not among the marker ids: {missing}")
    points, owner = [], []
    for k, defs in enumerate(seeds.values()):
        for ids in defs:
            points.append(uv[[index[n] for n in ids]].mean(axis=0))
            owner.append(k)
    _, nearest = cKDTree(np.array(points)).query(_texel_uv(int(size)))
    return np.asarray(owner, dtype=np.int64)[nearest].reshape(int(size), int(size))


def ramp_weights(labels, n_regions, ramp_texels, mask=None) -> np.ndarray:
    """Soft masks from a hard partition. labels : (T, T) int in [0, n_regions); ramp_texels : R >= 0,
    the width of the linear ramp across each boundary; mask : optional (T, T) bool (weights 0
    outside). -> (n_regions, T, T) float32, summing to 1 (inside mask). See the module docstring."""
    labels = np.asarray(labels)
    if labels.ndim != 2 or not np.issubdtype(labels.dtype, np.integer):
        raise InputError(None, "regions.labels", f"expected (T, T) integer labels, got {labels.shape} {labels.dtype}")
    if labels.size and (labels.min() < 0 or labels.max() >= n_regions):
        raise InputError(None, "regions.labels", f"labels must lie in [0, {n_regions})")
    R = float(ramp_texels)
    if not (R >= 0 and np.isfinite(R)):
        raise InputError(None, "regions.ramp_width", f"expected a finite width >= 0, got {ramp_texels}")
    H, W = labels.shape
    a = np.zeros((n_regions, H, W), np.float32)
    margin = int(np.ceil(R / 2)) + 2
    for k in range(n_regions):
        inside = labels == k
        if not inside.any():
            continue
        if R == 0:
            a[k] = inside
            continue
        rows, cols = np.flatnonzero(inside.any(axis=1)), np.flatnonzero(inside.any(axis=0))
        sl = (slice(max(rows[0] - margin, 0), rows[-1] + margin + 1),
              slice(max(cols[0] - margin, 0), cols[-1] + margin + 1))
        crop = inside[sl]  # beyond the crop every texel is outside and farther than R/2 from it
        s = np.where(crop, distance_transform_edt(crop) - 0.5, 0.5 - distance_transform_edt(~crop))
        a[k][sl] = np.clip(0.5 + s / R, 0.0, 1.0)
    w = a / a.sum(axis=0, keepdims=True)  # every texel has a >= 1/2 for its own region
    if mask is not None:
        mask = np.asarray(mask, bool)
        if mask.shape != labels.shape:
            raise InputError(None, "regions.mask", f"expected {labels.shape} like the labels, got {mask.shape}")
        w *= mask
    return w.astype(np.float32)


def region_weight_maps(marker_uv, marker_ids, size, *, ramp_width=0.03, mask=None, seeds=REGION_SEEDS) -> np.ndarray:
    """The 8 soft region masks of 4.2. marker_uv : (M, 2) in [0, 1]; marker_ids : (M,); size : T;
    ramp_width : width of the boundary ramp as a fraction of the map side (UV units, so the same
    at every T; 0 = hard partition); mask : optional (T, T) bool face texels.
    -> (8, T, T) float32 in REGIONS order, summing to 1 inside the face."""
    key = _digest(np.asarray(marker_uv, np.float64), list(marker_ids), int(size),
                  float(ramp_width), None if mask is None else np.asarray(mask, bool), seeds)
    with _MAPS_LOCK:        # a synthesiser per left-out prototype: the same maps each time
        maps = _MAPS.get(key)
    if maps is None:
        labels = region_labels(marker_uv, marker_ids, size, seeds=seeds)
        maps = ramp_weights(labels, len(seeds), float(ramp_width) * int(size), mask)
        maps.flags.writeable = False          # shared between the synthesisers
        with _MAPS_LOCK:
            while len(_MAPS) >= 4:       # (8, T, T) float32 each: 32 MB at 1024²
                _MAPS.pop(next(iter(_MAPS)))
            _MAPS[key] = maps
    return maps


_MAPS: dict[str, np.ndarray] = {}     # region_weight_maps' last results, by their inputs
_MAPS_LOCK = threading.Lock()         # scoring synthesises in threads


def _digest(*parts) -> str:
    """A digest of numpy arrays (dtype, shape and bytes) and plain values (their repr), for
    caching pure functions of them."""
    h = hashlib.sha1()
    for part in parts:
        if isinstance(part, np.ndarray):
            a = np.ascontiguousarray(part)
            h.update(f"{a.dtype}{a.shape}".encode() + a.tobytes())
        else:
            h.update(repr(part).encode())
    return h.hexdigest()


def blend_regions(per_region_images, weights) -> np.ndarray:
    """P = sum_k w_k P^k (thesis 4.2 boundary blending). per_region_images : (K, T, T, C) float32;
    weights : (K, T, T) float32 -> (T, T, C) float32. Only each region's support is visited."""
    imgs = np.asarray(per_region_images, np.float32)
    weights = np.asarray(weights, np.float32)
    if imgs.ndim != 4 or weights.shape != imgs.shape[:3]:
        raise InputError(None, "regions.per_region_images",
                         f"expected (K, T, T, C) matching weights {weights.shape}, got {imgs.shape}")
    K, H, W, C = imgs.shape
    out = np.zeros((H, W * C), np.float32)  # (T, T, C) viewed as rows of T*C floats
    for k in range(K):
        for rows, cols in _support_boxes(weights[k]):
            box = _channel_cols(cols, C)
            term = cv2.multiply(imgs[k].reshape(H, W * C)[rows, box], _repeat(weights[k][rows, cols], C))
            cv2.add(out[rows, box], term, dst=out[rows, box])
    return out.reshape(H, W, C)


def _support_boxes(w, band=64):
    """Boxes (row slice, col slice) covering w != 0: per band of rows, the columns' extent."""
    boxes = []
    for r0 in range(0, w.shape[0], band):
        nz = w[r0 : r0 + band]
        rows, cols = np.flatnonzero(nz.any(axis=1)), np.flatnonzero(nz.any(axis=0))
        if rows.size:
            boxes.append((slice(r0 + rows[0], r0 + rows[-1] + 1), slice(cols[0], cols[-1] + 1)))
    return boxes


def _channel_cols(cols, C):
    return slice(cols.start * C, cols.stop * C)


def _repeat(w, C):
    return np.ascontiguousarray(np.repeat(w, C, axis=1)) if C > 1 else np.ascontiguousarray(w)


class RegionBlender:
    """Per-edit synthesis of a UV map from prototypes with per-region weights (4.1 + 4.2).

    out(x) = sum_k w_k(x) sum_i W[k, i] P_i(x): each region visits only boxes covering its
    support (per band of 64 rows) and only the prototypes with a non-zero weight (the QP's
    weights are sparse), with in-place OpenCV arithmetic on views (no temporaries), so the
    cost is about sum_k nnz(W[k]) * |support_k| rather than 8 * m * T^2.

    region_weights : (K, T, T) float32 (from :func:`region_weight_maps`), fixed per UV layout.
    ``blend(prototypes (m, T, T, C) float32, W (K, m)) -> (T, T, C) float32``.
    """

    def __init__(self, region_weights, *, band=64):
        self.weights = np.asarray(region_weights, np.float32)
        if self.weights.ndim != 3:
            raise InputError(None, "regions.weights", f"expected (K, T, T), got {self.weights.shape}")
        self.boxes = [_support_boxes(w, band) for w in self.weights]
        self._box_weights = {}  # C -> per region, per box: the weights repeated over C channels

    def _weights_for(self, C):
        if C not in self._box_weights:
            self._box_weights[C] = [[_repeat(w[r, c], C) for r, c in boxes]
                                    for w, boxes in zip(self.weights, self.boxes)]
        return self._box_weights[C]

    def blend(self, prototypes, W) -> np.ndarray:
        P = np.asarray(prototypes, np.float32)
        W = np.asarray(W, dtype=np.float64)
        K, T = self.weights.shape[0], self.weights.shape[1]
        if P.ndim != 4 or P.shape[1:3] != (T, T):
            raise InputError(None, "regions.prototypes", f"expected (m, {T}, {T}, C), got {P.shape}")
        if W.shape != (K, P.shape[0]):
            raise InputError(None, "regions.W", f"expected ({K}, {P.shape[0]}) blend weights, got {W.shape}")
        C = P.shape[3]
        P2 = P.reshape(P.shape[0], T, T * C)
        out = np.zeros((T, T * C), np.float32)
        box_weights = self._weights_for(C)
        for k in range(K):
            used = np.flatnonzero(W[k])
            if used.size == 0:
                continue
            for (rows, cols), wk in zip(self.boxes[k], box_weights[k]):
                box = _channel_cols(cols, C)
                acc = np.multiply(P2[used[0], rows, box], np.float32(W[k, used[0]]))
                for i in used[1:]:
                    cv2.scaleAdd(P2[i, rows, box], float(W[k, i]), acc, dst=acc)  # acc += W P_i
                cv2.multiply(acc, wk, dst=acc)
                cv2.add(out[rows, box], acc, dst=out[rows, box])
        return out.reshape(T, T, C)
