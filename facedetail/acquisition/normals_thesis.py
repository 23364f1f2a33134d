"""Normal recovery by the thesis's modified shape from shading (Sec. 3.2, Eq. (1)-(2)): "thesis".

Frames: normals and light directions are in the camera frame (OpenCV: x right, y down,
z forward); a surface facing the camera has a negative z normal. The image's x (columns, right)
and y (rows, down) are the camera's x and y. The light direction L points from the surface
towards the light.

The thesis tilts the normal away from L towards the projected image gradient. On a convex
surface the image brightens towards the point that faces the light, so the gradient points to
the *other* side of L from the true normal: the method mirrors convex shapes (tested on a
sphere) and is close to right on concave ones (a bowl). It is kept exactly as written, as the
baseline; better variants live in :mod:`facedetail.acquisition.normals_guided`.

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

from facedetail.errors import InputError


def check_shading_inputs(image, light_dir, mask):
    """Validate the inputs of a normal-recovery method.

    image : (H, W, 3) linear RGB; light_dir : (3,) or (H, W, 3); mask : (H, W) bool ->
    I : (H, W) float64 mean of R, G, B; L : (3,) or (H, W, 3) float64 unit (as given);
    mask : (H, W) bool.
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
    I = (img[..., 0].astype(np.float64) + img[..., 1] + img[..., 2]) / 3.0
    finite = np.isfinite(I)
    if not finite.all() and not finite[m].all():
        raise InputError(None, "image", "image contains NaN or infinity inside the mask")
    L = np.asarray(light_dir, np.float64)
    if L.shape not in ((3,), (H, W, 3)):
        raise InputError(None, "light_dir", f"expected (3,) or ({H}, {W}, 3), got {L.shape}")
    n = np.sqrt(L[..., 0] ** 2 + L[..., 1] ** 2 + L[..., 2] ** 2)
    nm = n if L.ndim == 1 else n[m]
    if not np.all(np.isfinite(nm)) or np.any(nm < 1e-9):
        raise InputError(None, "light_dir", "light direction must be finite and non-zero "
                                            "inside the mask")
    L = L / np.maximum(n, 1e-300)[..., None]
    Lz = L[2] if L.ndim == 1 else L[..., 2][m]
    if not np.any(Lz < 0):
        raise InputError(None, "light_dir", "the light is behind the surface at every pixel: "
                                            "L (towards the light, camera frame) needs L_z < 0")
    Im = I[m]
    lo, hi = Im.min(), Im.max()
    if hi - lo <= 1e-12 * max(abs(lo), abs(hi), 1e-300) or hi <= 0:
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
    gx, gy = masked_gradient(I, mask)                  # ∇I = (Ix, Iy, 0)
    lx, ly, lz = L[..., 0], L[..., 1], L[..., 2]       # scalars or (H, W)
    d = gx * lx + gy * ly                              # ∇I·L
    Px, Py, Pz = gx - d * lx, gy - d * ly, -d * lz     # Eq. (1)
    Imin, Imax = I[mask].min(), I[mask].max()
    C = np.clip((I - Imin) / (Imax - Imin), 0.0, 1.0)
    S = np.sqrt(1.0 - C ** 2)
    Pn = np.sqrt(Px ** 2 + Py ** 2 + Pz ** 2)
    scale = max(np.abs(gx[mask]).max(), np.abs(gy[mask]).max(), 1e-300)
    has_tilt = Pn > 1e-9 * scale
    k = np.where(has_tilt, S / np.where(has_tilt, Pn, 1.0), 0.0)
    N = np.stack([C * lx + k * Px, C * ly + k * Py, C * lz + k * Pz], axis=2)  # Eq. (2)
    length = np.sqrt(N[..., 0] ** 2 + N[..., 1] ** 2 + N[..., 2] ** 2)
    fallback = length < 0.5                            # C = 0 and no tilt: N = L
    N /= np.where(fallback, 1.0, length)[..., None]
    if fallback.any():
        N[fallback] = np.broadcast_to(L, N.shape)[fallback]
    valid = mask & (lz < 0) & (has_tilt | (S < 1e-6))
    N[~mask] = 0.0
    return N.astype(np.float32), valid
