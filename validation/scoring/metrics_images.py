"""Image fidelity inside a mask: PSNR, SSIM and CIEDE2000 colour difference.

Used for relighting: the reconstruction re-rendered under unseen lights against the truth's
render. Images are (H, W, 3) float (or (H, W) for PSNR/SSIM), masks (H, W) bool.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from skimage.metrics import structural_similarity

from facedetail.errors import InputError
from validation.scoring.metrics_stats import summary_stats

#: PSNR (dB) reported for identical images (a report cannot hold infinity): the relighting
#: scores' cap, far above any render's noise floor.
PSNR_CAP_DB = 99.0

#: CIE 1931 2° D65 white point (x, y), the white of sRGB and of the Lab conversion.
_D65_XY = np.array([0.3127, 0.3290])


def _pair(a, b, mask) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check two images and a mask; return them as float64 arrays and a bool mask."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.shape != b.shape or a.ndim not in (2, 3):
        raise InputError(None, "b", f"expected two (H, W) or (H, W, C) images of one shape, "
                                    f"got {a.shape} and {b.shape}")
    m = np.asarray(mask)
    if m.dtype != bool or m.shape != a.shape[:2]:
        raise InputError(None, "mask", f"expected a bool array of shape {a.shape[:2]}, "
                                       f"got {m.dtype} {m.shape}")
    if not m.any():
        raise InputError(None, "mask", "no pixel to score (the mask is empty)")
    for name, img in (("a", a), ("b", b)):
        if not np.isfinite(img[m]).all():
            raise InputError(None, name, "non-finite values inside the mask")
    return a, b, m


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray, data_range: float) -> float:
    """Peak signal-to-noise ratio over the mask's pixels (all channels), in dB.

    PSNR = 10 log10(data_range² / MSE). a, b : (H, W) or (H, W, C) float; mask : (H, W) bool.
    Identical images give ``math.inf`` (as scikit-image does); a report cannot hold it, so
    the caller decides (report_json.flatten refuses non-finite numbers).
    """
    a, b, m = _pair(a, b, mask)
    if not data_range > 0:
        raise InputError(None, "data_range", f"expected a positive number, got {data_range}")
    mse = float(np.mean((a[m] - b[m]) ** 2))
    return math.inf if mse == 0.0 else float(10.0 * np.log10(data_range ** 2 / mse))


def ssim_masked(a: np.ndarray, b: np.ndarray, mask: np.ndarray, data_range: float,
                win_size: int = 7) -> float:
    """Mean SSIM over the mask's pixels.

    The SSIM map is scikit-image's ``structural_similarity(..., full=True)`` (uniform
    ``win_size`` window, channels averaged); windows near the mask's edge also see pixels just
    outside it, as they would see a background. a, b : (H, W) or (H, W, C) float;
    mask : (H, W) bool; data_range : max - min of the value scale (1.0 for [0, 1] images).
    """
    a, b, m = _pair(a, b, mask)
    if not data_range > 0:
        raise InputError(None, "data_range", f"expected a positive number, got {data_range}")
    if min(a.shape[:2]) < win_size:
        raise InputError(None, "a", f"image {a.shape[:2]} smaller than the SSIM window {win_size}")
    channel_axis = -1 if a.ndim == 3 else None
    _, smap = structural_similarity(a, b, win_size=win_size, data_range=data_range,
                                    channel_axis=channel_axis, full=True)
    if smap.ndim == 3:
        smap = smap.mean(axis=2)
    return float(smap[m].mean())


def _colour():
    """colour-science, imported on first use (about a second) without its matplotlib notice."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import colour
    return colour


def linear_srgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """Linear sRGB (white = 1) -> CIE L*a*b* (D65, L of white = 100), via colour-science.

    rgb : (..., 3) float, not clipped (values above 1 or out of gamut pass through).
    Returns (..., 3) float64.
    """
    colour = _colour()
    xyz = colour.RGB_to_XYZ(np.asarray(rgb, np.float64), "sRGB", apply_cctf_decoding=False)
    return colour.XYZ_to_Lab(xyz, illuminant=_D65_XY)


def ciede2000_map(a_linear_rgb: np.ndarray, b_linear_rgb: np.ndarray) -> np.ndarray:
    """Per-pixel CIEDE2000 colour difference (kL = kC = kH = 1).

    a_linear_rgb, b_linear_rgb : (..., 3) float linear sRGB. Returns (...) float64.
    """
    return _colour().delta_E(linear_srgb_to_lab(a_linear_rgb), linear_srgb_to_lab(b_linear_rgb),
                          method="CIE 2000")


def ciede2000_masked(a_linear_rgb: np.ndarray, b_linear_rgb: np.ndarray,
                     mask: np.ndarray) -> dict:
    """CIEDE2000 ΔE between two linear-sRGB images over the mask: {"mean", "median", "p90", "count"}.

    a_linear_rgb, b_linear_rgb : (H, W, 3) float linear sRGB, white = 1; mask : (H, W) bool.
    Conversion: linear sRGB -> XYZ (sRGB primaries, D65) -> L*a*b* (D65) -> colour.delta_E
    with method "CIE 2000". One ΔE of about 1 is a just-noticeable difference.
    """
    a, b, m = _pair(a_linear_rgb, b_linear_rgb, mask)
    if a.ndim != 3 or a.shape[2] != 3:
        raise InputError(None, "a_linear_rgb", f"expected (H, W, 3) RGB, got {a.shape}")
    return summary_stats(ciede2000_map(a[m], b[m]), ("mean", "median", "p90"), field="delta_e")
