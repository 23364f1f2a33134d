"""Painted colour markers: detection in an image and identification against predictions.

Detection segments pixels by *chromaticity* (rgb / (r + g + b)), which does not change when the
shading scales a painted albedo, finds connected components with OpenCV and gives each a
sub-pixel centroid weighted by how much of the pixel is marker: a pixel's chromaticity lies on
the segment between the local skin's chromaticity (median of a ring around the blob) and the
marker's, and its position along that segment is the weight.

Pixel coordinates follow OpenCV: the centre of the top-left pixel is (0, 0), x right, y down.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from facedetail.errors import InputError
from facedetail.geometry.vectors import lengths


@dataclass(frozen=True)
class Detections:
    """centroids : (N, 2) float64 pixels (x, y); areas : (N,) float64, marker area in pixels
    (the sum of the per-pixel weights)."""

    centroids: np.ndarray
    areas: np.ndarray


@dataclass(frozen=True)
class Identification:
    """pixels : (M, 2) float64, NaN where not ``found``; found : (M,) bool;
    status : tuple of M strings, "ok", "missing" or "ambiguous"; detection : (M,) int64 index into
    the detections (-1 when missing)."""

    pixels: np.ndarray
    found: np.ndarray
    status: tuple
    detection: np.ndarray


def _chromaticity(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = rgb.sum(axis=-1)
    return rgb / np.maximum(s, 1e-12)[..., None], s


def detect_markers(image, colour_linear, *, mask=None, min_area_px: float = 3,
                   max_area_px: float | None = None, max_chroma_distance: float = 0.12,
                   min_brightness: float = 0.02, ring_px: int = 3) -> Detections:
    """Find blobs of the marker colour and their sub-pixel centroids.

    image : (H, W, 3) float32 linear RGB; colour_linear : (3,) linear RGB of the painted marker;
    mask : (H, W) bool or None, where to look; min_area_px / max_area_px : accepted marker areas;
    max_chroma_distance : a pixel whose chromaticity is within this (Euclidean) distance of the
        marker's seeds a blob; min_brightness : pixels darker than this fraction of the image's
        99th-percentile brightness (r + g + b) are ignored (their chromaticity is noise);
    ring_px : width of the ring around a blob that gives the local skin chromaticity.
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(None, "image", f"expected (H, W, 3) linear RGB, got shape {img.shape}")
    img = img.astype(np.float64)
    if not np.all(np.isfinite(img)):
        raise InputError(None, "image", "image contains NaN or infinity")
    colour = np.asarray(colour_linear, np.float64).reshape(-1)
    if colour.shape != (3,) or not np.all(np.isfinite(colour)) or colour.min() < 0 \
            or colour.sum() <= 0:
        raise InputError(None, "colour_linear", f"expected 3 non-negative linear RGB values, "
                                                f"not all zero; got {colour_linear!r}")
    H, W = img.shape[:2]
    if mask is None:
        mask = np.ones((H, W), bool)
    mask = np.asarray(mask, bool)
    if mask.shape != (H, W):
        raise InputError(None, "mask", f"expected ({H}, {W}) booleans, got shape {mask.shape}")

    chroma, bright = _chromaticity(img)
    ref = np.percentile(bright[mask], 99) if mask.any() else 0.0
    if ref <= 0:
        raise InputError(None, "image", "image is black where markers are searched")
    lit = mask & (bright > min_brightness * ref)
    m = colour / colour.sum()
    seed = lit & (lengths(chroma - m) < max_chroma_distance)

    n, labels, stats, _ = cv2.connectedComponentsWithStats(seed.astype(np.uint8), connectivity=8)
    pad = ring_px + 2
    cents, areas = [], []
    yy, xx = np.mgrid[0:H, 0:W]
    for k in range(1, n):
        x0, y0, w, h = stats[k, :4]
        xa, ya = max(x0 - pad, 0), max(y0 - pad, 0)
        xb, yb = min(x0 + w + pad, W), min(y0 + h + pad, H)
        blob = (labels[ya:yb, xa:xb] == k).astype(np.uint8)
        grow = lambda r: cv2.dilate(blob, np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0  # noqa: E731
        support = grow(1) & lit[ya:yb, xa:xb]
        ring = grow(1 + ring_px) & ~grow(1) & lit[ya:yb, xa:xb]
        c = chroma[ya:yb, xa:xb]
        if ring.sum() >= 3:
            bg = np.median(c[ring], axis=0)
            d = m - bg
            wgt = ((c - bg) @ d) / max(d @ d, 1e-12)   # position along skin -> marker
            wgt = np.clip(wgt, 0.0, 1.0) * support
        else:                                            # no skin around it: plain blob
            wgt = blob.astype(np.float64)
        a = wgt.sum()
        if a <= 0 or a < min_area_px or (max_area_px is not None and a > max_area_px):
            continue
        cents.append(((wgt * xx[ya:yb, xa:xb]).sum() / a, (wgt * yy[ya:yb, xa:xb]).sum() / a))
        areas.append(a)
    return Detections(np.asarray(cents, np.float64).reshape(-1, 2), np.asarray(areas, np.float64))


def identify_markers(det: Detections, predicted_px, *, max_distance_px: float,
                     ambiguity_margin_px: float | None = None) -> Identification:
    """Assign detections to predicted marker positions, one to one (Hungarian assignment).

    det : Detections; predicted_px : (M, 2) float64 pixels -> Identification.
    A marker with no detection within ``max_distance_px`` is "missing". The assignment minimises
    the summed pixel distance, a missing marker costing ``max_distance_px``. A matched marker is
    "ambiguous" when the best assignment that gives it another detection (the others may
    rearrange) costs less than ``ambiguity_margin_px`` (default a quarter of ``max_distance_px``)
    more: another detection is about as close. Only "ok" markers are ``found``; the others get
    NaN pixels and must not be used.
    """
    pred = np.asarray(predicted_px, np.float64)
    if pred.ndim != 2 or pred.shape[1] != 2 or not np.all(np.isfinite(pred)):
        raise InputError(None, "predicted_px", f"expected finite (M, 2) pixels, got {pred.shape}")
    if not max_distance_px > 0:
        raise InputError(None, "max_distance_px", f"expected > 0, got {max_distance_px}")
    margin = 0.25 * max_distance_px if ambiguity_margin_px is None else ambiguity_margin_px
    c = np.asarray(det.centroids, np.float64).reshape(-1, 2)
    M, N = len(pred), len(c)
    big = 1e6 * max_distance_px
    dist = np.linalg.norm(pred[:, None, :] - c[None, :, :], axis=2)
    cost = np.full((M, N + M), big)
    cost[:, :N] = np.where(dist <= max_distance_px, dist, big)
    cost[np.arange(M), N + np.arange(M)] = max_distance_px   # "missing" slot of each marker

    def solve(cst):
        r, col = linear_sum_assignment(cst)
        return cst[r, col].sum(), col

    best, col = solve(cost)
    status, idx = [], np.full(M, -1, np.int64)
    for i in range(M):
        j = col[i]
        if j >= N:
            status.append("missing")
            continue
        denied = cost.copy()
        denied[i, j] = big
        denied[i, N + i] = big                  # it must take another detection
        alt, _ = solve(denied)
        status.append("ambiguous" if alt < big and alt - best < margin else "ok")
        idx[i] = j
    found = np.array([s == "ok" for s in status], bool)
    pixels = np.full((M, 2), np.nan)
    pixels[found] = c[idx[found]]
    return Identification(pixels, found, tuple(status), idx)
