"""Normal recovery by the thesis's modified shape from shading, Sec. 3.2, Eq. (1)-(2): method "thesis".

Frames: normals and light directions are in the camera frame (OpenCV: x right, y down,
z forward); a surface facing the camera has a negative z normal. The image's x (columns, right)
and y (rows, down) are the camera's x and y. The light direction L points from the surface
towards the light.

The thesis tilts the normal away from L towards the projected image gradient. On a convex
surface the image brightens towards the point that faces the light, so the gradient points to
the *other* side of L from the true normal: the method mirrors convex shapes (tested on a
sphere) and is close to right on concave ones (a bowl). It is kept exactly as written, as the
baseline; better variants live in :mod:`facedetail.normals_guided`.

Decisions where the thesis is silent:

- the gradient uses central differences between mask pixels, one-sided ones at the mask's edge
  (neighbours outside the mask are never used), and is zero for an isolated pixel;
- where ``‖P‖ = 0`` (no gradient across L) the tilt direction is undefined: N = L (the S term is
  dropped), and the pixel is valid only if S = 0 there (C = 1, the term vanishes anyway);
- a pixel whose light lies behind the camera-facing hemisphere (``L_z >= 0``) is invalid, and an
  image with no such pixel is an error; so is one with no contrast (``I_max = I_min``), for which
  C = 0/0: a uniformly lit plane, or a black image.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError


def check_shading_inputs(image, light_dir, mask):
    """Validate the inputs of a normal-recovery method.

    image : (H, W, 3) linear RGB; light_dir : (3,) or (H, W, 3); mask : (H, W) bool ->
    I : (H, W) float64 mean of R, G, B; L : (H, W, 3) float64 unit; mask : (H, W) bool.
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(None, "image", f"expected (H, W, 3) linear RGB, got shape {img.shape}")
    H, W = img.shape[:2]
    m = np.asarray(mask)
    if m.shape != (H, W) or m.dtype != bool:
        raise InputError(None, "mask", f"expected ({H}, {W}) bool, got {m.shape} {m.dtype}")
    if not m.any():
        raise InputError(None, "mask", "mask selects no pixel")
    if not np.all(np.isfinite(img[m])):
        raise InputError(None, "image", "image contains NaN or infinity inside the mask")
    L = np.asarray(light_dir, np.float64)
    if L.shape == (3,):
        L = np.broadcast_to(L, (H, W, 3))
    if L.shape != (H, W, 3):
        raise InputError(None, "light_dir", f"expected (3,) or ({H}, {W}, 3), got {L.shape}")
    Lm = L[m]
    n = np.linalg.norm(Lm, axis=1)
    if not np.all(np.isfinite(Lm)) or np.any(n < 1e-9):
        raise InputError(None, "light_dir", "light direction must be finite and non-zero "
                                            "inside the mask")
    L = L / np.maximum(np.linalg.norm(L, axis=2, keepdims=True), 1e-300)
    if not np.any(L[m][:, 2] < 0):
        raise InputError(None, "light_dir", "the light is behind the surface at every pixel: "
                                            "L (towards the light, camera frame) needs L_z < 0")
    I = img.astype(np.float64).mean(axis=2)
    if np.ptp(I[m]) <= 1e-12 * max(abs(I[m]).max(), 1e-300) or I[m].max() <= 0:
        raise InputError(None, "image", "no shading contrast in the mask (I_max = I_min: a "
                                        "black or uniformly lit image)")
    return I, L, m


def masked_gradient(I: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Image gradient (dI/dx, dI/dy) per pixel, using only mask pixels.

    I : (H, W) float64; mask : (H, W) bool -> gx, gy : (H, W) float64 (0 outside the mask).
    """
    def along(axis):
        def shifted(k):
            Ip = np.roll(I, k, axis=axis)
            mp = np.roll(mask, k, axis=axis)
            edge = [slice(None)] * 2
            edge[axis] = slice(0, 1) if k > 0 else slice(-1, None)
            mp[tuple(edge)] = False            # no wrap-around
            return Ip, mp
        Ib, mb = shifted(1)     # previous pixel (x-1 or y-1)
        If, mf = shifted(-1)    # next pixel
        g = np.where(mb & mf, 0.5 * (If - Ib),
                     np.where(mf, If - I, np.where(mb, I - Ib, 0.0)))
        return np.where(mask, g, 0.0)
    return along(1), along(0)


def recover_normals_thesis(image, light_dir, mask):
    """Thesis normal recovery, Eq. (1)-(2).

    image : (H, W, 3) float32 linear RGB; light_dir : (3,) or (H, W, 3) unit vectors towards the
    light, camera frame; mask : (H, W) bool pixels to estimate ->
    normals : (H, W, 3) float32 unit camera-frame normals (0 outside the mask); valid : (H, W) bool.
    """
    I, L, mask = check_shading_inputs(image, light_dir, mask)
    gx, gy = masked_gradient(I, mask)
    grad = np.stack([gx, gy, np.zeros_like(gx)], axis=2)          # ∇I = (Ix, Iy, 0)
    P = grad - np.sum(grad * L, axis=2, keepdims=True) * L         # Eq. (1)
    Imin, Imax = I[mask].min(), I[mask].max()
    C = np.clip((I - Imin) / (Imax - Imin), 0.0, 1.0)
    S = np.sqrt(1.0 - C ** 2)
    Pn = np.linalg.norm(P, axis=2)
    scale = max(np.abs(grad[mask]).max(), 1e-300)
    has_tilt = Pn > 1e-9 * scale
    Phat = np.where(has_tilt[..., None], P / np.where(has_tilt, Pn, 1.0)[..., None], 0.0)
    N = C[..., None] * L + S[..., None] * Phat                     # Eq. (2)
    N /= np.maximum(np.linalg.norm(N, axis=2, keepdims=True), 1e-300)
    N = np.where(np.linalg.norm(N, axis=2, keepdims=True) > 0.5, N, L)
    valid = mask & (L[..., 2] < 0) & (has_tilt | (S < 1e-6))
    N = np.where(mask[..., None], N, 0.0)
    return N.astype(np.float32), valid
