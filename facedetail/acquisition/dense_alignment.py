"""Dense alignment of an expression's UV maps to the neutral's by optical flow on the skin's own
texture (not in the thesis, whose NDM subtraction is aligned by the markers alone, 3.3; issue
#15 of the project).

Both UV maps already come through coarse heads deformed to the same markers, so they agree at the
markers and drift between them: where the skin slides, the same freckle lands a few texels apart.
The flow (OpenCV's DIS) is computed from the neutral's UV texture to the expression's on an
albedo-like image — the log of the texture less its local mean over ``shading_sigma`` texels —
which keeps blemishes and freckles and drops the broad shading that differs between the two
expressions; the wrinkles' own narrow shading stays in it, which the flow's smoothness and a
median over its field mostly ride over. The expression's maps are then resampled at the
neutral's texels plus the flow, so the NDM subtracts the same skin point from itself.
"""

from __future__ import annotations

import cv2
import numpy as np

MAX_FLOW_FRACTION = 0.02   # a flow longer than this share of the map's side is not trusted


def albedo_like(texture: np.ndarray, valid: np.ndarray, shading_sigma: float) -> np.ndarray:
    """(T, T, 3) linear texture and its (T, T) valid mask -> (T, T) uint8: log luminance less
    its local mean (Gaussian σ = ``shading_sigma`` texels), stretched to 8 bits over the valid
    texels (0.5 % tails clipped); invalid texels are filled with their local mean."""
    lum = np.asarray(texture, np.float32) @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    lg = np.log(np.maximum(lum, 1e-4))
    w = valid.astype(np.float32)
    k = (0, 0)
    num = cv2.GaussianBlur(lg * w, k, shading_sigma)
    den = cv2.GaussianBlur(w, k, shading_sigma)
    mean = num / np.maximum(den, 1e-6)
    hp = np.where(valid, lg - mean, 0.0)
    lo, hi = (np.percentile(hp[valid], [0.5, 99.5]) if valid.any() else (-1.0, 1.0))
    out = np.clip((hp - lo) / max(hi - lo, 1e-6), 0, 1) * 255
    return out.astype(np.uint8)


def texture_flow(neutral_tex: np.ndarray, neutral_valid: np.ndarray, expr_tex: np.ndarray,
                 expr_valid: np.ndarray, *, shading_sigma: float = 6.0) -> np.ndarray:
    """(T, T, 2) float32 flow (dx, dy) in texels: the neutral's texel (i, j) shows the skin point
    that the expression's map shows at (j + dx, i + dy). Zero where either map is invalid or
    the flow is longer than MAX_FLOW_FRACTION of the side."""
    a = albedo_like(neutral_tex, neutral_valid, shading_sigma)
    b = albedo_like(expr_tex, expr_valid, shading_sigma)
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    flow = dis.calc(a, b, None)
    T = a.shape[0]
    both = neutral_valid & expr_valid
    too_long = np.linalg.norm(flow, axis=-1) > MAX_FLOW_FRACTION * T
    flow[~both | too_long] = 0
    return flow.astype(np.float32)


def warp_by_flow(maps: np.ndarray, valid: np.ndarray, flow: np.ndarray):
    """The expression's (T, T, C) maps and (T, T) valid mask resampled at the neutral's texels
    plus ``flow`` (texture_flow): ((T, T, C) float32, (T, T) bool, valid where every texel the
    bilinear lookup touches is)."""
    T = maps.shape[0]
    j, i = np.meshgrid(np.arange(T, dtype=np.float32), np.arange(T, dtype=np.float32))
    mx, my = j + flow[..., 0], i + flow[..., 1]
    out = cv2.remap(np.ascontiguousarray(maps, np.float32), mx, my, cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    ok = cv2.remap(valid.astype(np.float32), mx, my, cv2.INTER_LINEAR,
                   borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0.999
    return out.reshape(maps.shape), ok
