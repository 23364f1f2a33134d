"""Dense multi-view stereo in the center camera: a plane sweep around a prior surface, scored by
normalised cross-correlation with the other views (not in the thesis, which triangulates only
its markers; issue #15 of the project).

The rig's three cameras see the face from -20°, 0° and +20°. The coarse head (the generic head
deformed to the markers, 4.3) is within a few mm of the face, so the search needs no rectified
pairs and no global disparity range: every center pixel keeps the ray through it and tries
depths ``z0 + δ`` for offsets δ around the prior's z-depth ``z0``. A pixel's window is warped into
each other view *through the prior surface shifted by δ*, so a slanted face is compared on its
own slant, not as a fronto-parallel patch. Lambertian skin sends the same radiance to every
camera, and NCC is blind to any remaining gain and offset.

Per pixel, the score of δ is the mean NCC over the views that see the point (the prior's own
z-buffer in that view decides, so the side of the nose does not vote from the camera it hides
from); the best δ is refined to a fraction of a step by a parabola through its neighbours. A
depth counts when its peak score is above ``min_score``, lies inside the sweep (not at its
ends) and its window holds texture above the image noise (``min_std``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from facedetail.geometry.cameras import Camera
from facedetail.geometry.raster import rasterize

LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)  # Rec. 709 luminance of linear RGB


@dataclass
class StereoDepth:
    """A depth map of the reference camera.

    depth : (H, W) float32 z-depth mm (0 where not valid); score : (H, W) float32 peak NCC in
    [-1, 1] (0 where not valid); valid : (H, W) bool; views : (H, W) uint8 how many other views
    scored the pixel."""

    depth: np.ndarray
    score: np.ndarray
    valid: np.ndarray
    views: np.ndarray

    def points(self, cam: Camera) -> np.ndarray:
        """The valid pixels as world points (N, 3) mm, in row-major pixel order."""
        ys, xs = np.nonzero(self.valid)
        return cam.backproject(np.stack([xs, ys], 1).astype(np.float64), self.depth[ys, xs])


def luminance(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) linear RGB -> (H, W) float32 luminance."""
    return np.ascontiguousarray(np.asarray(image, np.float32) @ LUMA)


def view_raster(vertices: np.ndarray, faces: np.ndarray, cam: Camera):
    """A mesh (V, 3) rasterised in ``cam`` (perspective): (face_id (H, W), bary (H, W, 3))."""
    return rasterize(cam.project(vertices), cam.depth(vertices), faces, cam.width, cam.height,
                     perspective=True)


def zbuffer(vertices: np.ndarray, faces: np.ndarray, cam: Camera,
            raster: tuple | None = None) -> np.ndarray:
    """(H, W) float32 z-depth of a mesh (V, 3) seen by ``cam``; +inf where it is not.
    ``raster``: its view_raster in ``cam``, if already made."""
    fid, bary = raster if raster is not None else view_raster(vertices, faces, cam)
    z = cam.depth(vertices)
    inv = (bary * (1.0 / z)[faces[np.maximum(fid, 0)]]).sum(-1)
    return np.where(fid >= 0, 1.0 / np.maximum(inv, 1e-12), np.inf).astype(np.float32)


def _box(a: np.ndarray, w: int) -> np.ndarray:
    return cv2.boxFilter(a, cv2.CV_32F, (w, w), normalize=True, borderType=cv2.BORDER_REPLICATE)


def _ncc(a, a_mean, a_var, b, b_mean, b_var, w: int, eps: float) -> np.ndarray:
    """NCC of the w×w windows of two images (h, w), given each one's windowed mean and
    variance (h, w), per pixel, (h, w) float32."""
    cov = _box(a * b, w) - a_mean * b_mean
    return cov / np.sqrt(np.maximum(a_var, eps) * np.maximum(b_var, eps))


_BEYOND = np.float32(-2.0)     # the cost of an offset past a pixel's limit (NCC >= -1)


def plane_sweep(images: dict, cameras: dict, reference: str, prior_depth: np.ndarray,
                prior_mask: np.ndarray, occluders: dict, *, offsets_mm: np.ndarray,
                window: int = 11, min_score: float = 0.6, min_std: float = 0.004,
                occlusion_mm: float = 2.0, limit_mm: np.ndarray | None = None) -> StereoDepth:
    """Depth of the ``reference`` view's pixels by a sweep of ``offsets_mm`` around a prior.

    images : view -> (H, W) float32 luminance (linear); cameras : view -> Camera; prior_depth :
    (H, W) z-depth mm of the prior surface in the reference view; prior_mask : (H, W) bool, the
    pixels to solve; occluders : view -> (H, W) z-buffer of the prior in that view (zbuffer),
    for the visibility test; offsets_mm : (D,) increasing offsets of z; window : odd window
    side in pixels; min_score : least peak NCC; min_std : least standard deviation of the
    reference window (linear units); occlusion_mm : a point farther than the other view's
    z-buffer by this much is hidden there; limit_mm : (H, W) the largest |offset| each pixel
    may take (None: every offset), a peak at its limit being no peak. Returns a StereoDepth of
    the reference view's size.
    """
    cam = cameras[reference]
    H, W = prior_depth.shape
    out = StereoDepth(np.zeros((H, W), np.float32), np.zeros((H, W), np.float32),
                      np.zeros((H, W), bool), np.zeros((H, W), np.uint8))
    ys, xs = np.nonzero(prior_mask)
    if not len(ys):
        return out
    pad = window
    y0, y1 = max(ys.min() - pad, 0), min(ys.max() + pad + 1, H)
    x0, x1 = max(xs.min() - pad, 0), min(xs.max() + pad + 1, W)
    sub = (slice(y0, y1), slice(x0, x1))
    h, w = y1 - y0, x1 - x0
    z0 = np.where(prior_mask[sub], prior_depth[sub], np.nan)
    # holes of the prior inside the box: the nearest valid depth keeps the warp sane there
    z0 = _fill_nearest(z0)
    ref = images[reference][sub].astype(np.float32)
    ref_mean = _box(ref, window)
    ref_var = _box(ref * ref, window) - ref_mean * ref_mean
    eps = 1e-10
    # per pixel: the ray r (camera frame, z = 1); a point at depth z is C + z d in the world
    u, v = np.meshgrid(np.arange(x0, x1, dtype=np.float64), np.arange(y0, y1, dtype=np.float64))
    r = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(cam.K).T
    d = r @ cam.R_w2c                                        # world direction, (h, w, 3)
    others = [n for n in cameras if n != reference]
    lin = {}
    for n in others:
        c = cameras[n]
        # the homogeneous pixel in view n of the point at depth z: a + z b, kept per component
        a = c.K @ (c.R_w2c @ cam.centre_mm + c.t_w2c_mm)
        b = d @ (c.K @ c.R_w2c).T
        lin[n] = (a.astype(np.float32), [np.ascontiguousarray(b[..., i], np.float32)
                                         for i in range(3)])
    z0 = z0.astype(np.float32)
    seen = {}
    for n in others:
        px, py, zn = _project(lin[n], z0)
        zb = cv2.remap(occluders[n], px, py, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                       borderValue=0.0)
        # visibility of the prior surface itself from view n
        seen[n] = (zn <= zb + occlusion_mm) & (px >= 0) & (py >= 0) \
            & (px <= cameras[n].width - 1) & (py <= cameras[n].height - 1)
    D = len(offsets_mm)
    cost = np.full((D, h, w), -1.0, np.float32)
    lim = None if limit_mm is None else np.asarray(limit_mm, np.float32)[sub]
    # the pairs scored: the reference with each other view, and the other views with each
    # other (left–right has twice the baseline), each where both of its views see the point
    pairs = [(reference, n) for n in others] + [(a, b) for i, a in enumerate(others)
                                                for b in others[i + 1:]]
    seen[reference] = np.ones((h, w), bool)
    pair_seen = {p: seen[p[0]] & seen[p[1]] for p in pairs}
    count = sum(pair_seen[p].astype(np.float32) for p in pairs)
    stats = {reference: (ref, ref_mean, ref_var)}
    for k, delta in enumerate(offsets_mm):
        z = z0 + np.float32(delta)
        for n in others:
            px, py, _ = _project(lin[n], z)
            warped = cv2.remap(images[n], px, py, cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REPLICATE)
            m = _box(warped, window)
            stats[n] = (warped, m, _box(warped * warped, window) - m * m)
        total = np.zeros((h, w), np.float32)
        for p in pairs:
            total += np.where(pair_seen[p], _ncc(*stats[p[0]], *stats[p[1]], window, eps), 0)
        cost[k] = total / np.maximum(count, 1)
        if lim is not None:
            cost[k][np.abs(np.float32(delta)) > lim] = _BEYOND
    best = np.argmax(cost, axis=0)
    kk = np.clip(best, 1, D - 2)
    c0 = np.take_along_axis(cost, (kk - 1)[None], 0)[0]
    c1 = np.take_along_axis(cost, kk[None], 0)[0]
    c2 = np.take_along_axis(cost, (kk + 1)[None], 0)[0]
    den = c0 - 2 * c1 + c2
    frac = np.where(den < 0, 0.5 * (c0 - c2) / np.where(den < 0, den, -1), 0.0)
    frac = np.clip(frac, -0.5, 0.5)
    step = np.interp(kk + frac, np.arange(D), offsets_mm)
    ok = (prior_mask[sub] & (count > 0) & (best > 0) & (best < D - 1) & (c1 >= min_score)
          & (c0 > _BEYOND) & (c2 > _BEYOND)
          & (np.sqrt(np.maximum(ref_var, 0)) >= min_std))
    out.depth[sub] = np.where(ok, z0 + step, 0).astype(np.float32)
    out.score[sub] = np.where(ok, c1, 0)
    out.valid[sub] = ok
    out.views[sub] = count.astype(np.uint8)
    return out


def _project(lin, z: np.ndarray):
    """Pixels (px, py) and z-depth of the points at depths ``z`` (h, w) in a view whose
    homogeneous pixel is a + z b (``lin`` = (a (3,), [b_x, b_y, b_z] (h, w) each))."""
    a, (bx, by, bz) = lin
    w = a[2] + z * bz
    return (a[0] + z * bx) / w, (a[1] + z * by) / w, w


def _fill_nearest(z: np.ndarray) -> np.ndarray:
    """NaNs of (h, w) replaced by the nearest finite value (all-NaN stays NaN)."""
    bad = ~np.isfinite(z)
    if not bad.any() or bad.all():
        return z
    from scipy.ndimage import distance_transform_edt
    idx = distance_transform_edt(bad, return_distances=False, return_indices=True)
    return z[tuple(idx)]
