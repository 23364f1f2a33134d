"""Angular error of normals and of normal difference maps (NDMs), and NDM scale bands.

All angles are reported in degrees. Invalid pixels are excluded by the caller with the mask
(``angular_error_deg(n_est[mask], n_true[mask])``): a zero-length or non-finite vector is an
error here, never a silent NaN.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter

from facedetail.errors import InputError
from facedetail.geometry.vectors import lengths
from validation.scoring.metrics_stats import shares_under, summary_stats

#: Thresholds (degrees) of the ``under_<t>deg`` shares in ``angular_stats``.
ANGLE_THRESHOLDS_DEG = (5.0, 10.0, 20.0)


def _unit(v: np.ndarray, field: str) -> np.ndarray:
    """Normalise the last axis of v (..., 3) float64; raise on zero-length or non-finite rows."""
    if v.ndim < 1 or v.shape[-1] != 3:
        raise InputError(None, field, f"expected (..., 3) vectors, got shape {v.shape}")
    length = lengths(v)[..., None]
    bad = ~np.isfinite(length[..., 0]) | (length[..., 0] <= 1e-12)
    if bad.any():
        raise InputError(None, field, f"{int(bad.sum())} of {bad.size} vectors are zero-length "
                                      "or non-finite (exclude invalid pixels with the mask)")
    return v / length


def angular_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between vectors a and b, in degrees, after normalising both.

    a, b : (..., 3) float, broadcastable. Returns (...) float64 in [0, 180].
    Uses atan2(|a×b|, a·b), which stays accurate near 0° and 180° where arccos(a·b) loses
    half the digits (arccos of 1 - 1e-16 is already 1.5e-8 rad off).
    """
    ua = _unit(np.asarray(a, np.float64), "a")
    ub = _unit(np.asarray(b, np.float64), "b")
    ua, ub = np.broadcast_arrays(ua, ub)
    sin = lengths(np.cross(ua, ub))
    cos = np.einsum("...i,...i->...", ua, ub)
    return np.degrees(np.arctan2(sin, cos))


def angular_stats(err_deg: np.ndarray) -> dict:
    """Summary of angular errors (degrees).

    err_deg : (N,) float64, finite. Returns {"mean", "median", "rms", "p90", "under_5deg",
    "under_10deg", "under_20deg", "count"}: statistics in degrees, shares in [0, 1] (strictly
    below the threshold). An empty input gives ``{"count": 0}`` and omits the rest (no NaN).
    """
    keys = ("mean", "median", "rms", "p90")
    out = summary_stats(err_deg, keys, field="err_deg")
    out.update(shares_under(err_deg, ANGLE_THRESHOLDS_DEG, "deg", field="err_deg"))
    return out


def ndm_angular_error_deg(n_neutral_true: np.ndarray, ndm_est: np.ndarray,
                          n_expr_true: np.ndarray) -> np.ndarray:
    """Angular error of an estimated NDM, in degrees.

    The NDM is ``NM_exp - NM_neu`` (thesis §3.3), so the true neutral normal plus a perfect NDM is
    the true expression normal. The error is the angle between ``n_neutral_true + ndm_est``
    and ``n_expr_true``: it scores the NDM alone, not the method's own neutral normals.

    n_neutral_true, ndm_est, n_expr_true : (..., 3) float, broadcastable. Returns (...) float64.
    """
    detailed = np.asarray(n_neutral_true, np.float64) + np.asarray(ndm_est, np.float64)
    return angular_error_deg(detailed, n_expr_true)


def _mask2d(mask, shape: tuple[int, ...], field: str = "mask") -> np.ndarray:
    m = np.asarray(mask)
    if m.dtype != bool or m.shape != shape:
        raise InputError(None, field, f"expected a bool array of shape {shape}, "
                                      f"got {m.dtype} {m.shape}")
    return m


def split_by_scale(ndm: np.ndarray, mask: np.ndarray, sigma_px: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Split an NDM into a coarse band and a fine (wrinkle) band.

    coarse = G_σ * (ndm · mask) / G_σ * mask inside the mask (normalised convolution: pixels
    outside the mask neither count nor pull the average towards zero at its edge);
    fine = ndm - coarse. Both are 0 outside the mask. A sinusoid of frequency f cycles/px far
    from the mask's edge keeps the share exp(-2π²σ²f²) of its amplitude in the coarse band.
    Within about 3σ of the mask's edge the window is truncated and the split is approximate: a
    3-px wrinkle pattern, gone from the coarse band in the interior, leaks up to about 8 % of its
    amplitude into it at the edge (σ = 3 px).

    ndm : (H, W, 3) float; mask : (H, W) bool; sigma_px : Gaussian standard deviation in pixels.
    Returns (coarse, fine), each (H, W, 3) float32.
    """
    v = np.asarray(ndm, np.float64)
    if v.ndim != 3 or v.shape[2] != 3:
        raise InputError(None, "ndm", f"expected (H, W, 3), got shape {v.shape}")
    m = _mask2d(mask, v.shape[:2])
    if not (np.isfinite(sigma_px) and sigma_px > 0):
        raise InputError(None, "sigma_px", f"expected a positive number of pixels, got {sigma_px}")
    if not np.isfinite(v[m]).all():
        raise InputError(None, "ndm", "non-finite values inside the mask")
    mf = m.astype(np.float64)
    weight = gaussian_filter(mf, sigma_px, mode="constant", cval=0.0)
    coarse = np.zeros_like(v)
    for c in range(3):
        num = gaussian_filter(np.where(m, v[..., c], 0.0), sigma_px, mode="constant", cval=0.0)
        # inside the mask the weight includes the pixel's own kernel tap, so it is > 0
        coarse[..., c] = np.where(m, num / np.where(m, weight, 1.0), 0.0)
    coarse32 = coarse.astype(np.float32)
    fine32 = np.where(m[..., None], v.astype(np.float32) - coarse32, 0.0).astype(np.float32)
    return coarse32, fine32


def ndm_band_errors_deg(n_neutral_true: np.ndarray, ndm_est: np.ndarray, ndm_true: np.ndarray,
                        mask: np.ndarray, sigma_px: float, true_split: tuple | None = None
                        ) -> dict[str, np.ndarray]:
    """Angular NDM error per scale band, over the mask's pixels, in degrees.

    Both NDMs are split with ``split_by_scale`` (same mask and σ). Each band is scored by putting
    the estimated band in place of the true one and keeping the true other band:
      coarse: angle(n_neu + coarse_est + fine_true, n_neu + ndm_true)
      fine:   angle(n_neu + coarse_true + fine_est, n_neu + ndm_true)
    so an error in the wrinkles does not show up in the coarse band and vice versa.

    n_neutral_true, ndm_est, ndm_true : (H, W, 3) float; mask : (H, W) bool; true_split:
    ``split_by_scale(ndm_true, mask, sigma_px)`` if already at hand (several estimates scored on
    one mask). Returns {"coarse": (M,) float64, "fine": (M,) float64}, M = mask.sum().
    """
    m = _mask2d(mask, np.shape(ndm_true)[:2])
    c_est, f_est = split_by_scale(ndm_est, m, sigma_px)
    c_true, f_true = split_by_scale(ndm_true, m, sigma_px) if true_split is None else true_split
    n0 = np.asarray(n_neutral_true, np.float64)[m]
    truth = n0 + np.asarray(ndm_true, np.float64)[m]
    coarse_only = n0 + c_est[m] + f_true[m]
    fine_only = n0 + c_true[m] + f_est[m]
    return {"coarse": angular_error_deg(coarse_only, truth),
            "fine": angular_error_deg(fine_only, truth)}
