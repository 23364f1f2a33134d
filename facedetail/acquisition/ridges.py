"""Sato's tubeness (a ridge filter), as ``skimage.filters.sato`` computes it, with short kernels.

For each scale sigma the Hessian comes from two successive first-order Gaussian derivatives of
standard deviation sigma / sqrt(2) each (scikit-image's construction), and the response is
``sigma² max(λ₁, 0)`` with λ₁ the larger eigenvalue of the Hessian of the field with its dark
ridges (valleys, where it curves up across the ridge), i.e. of the negated field for bright ridges;
the result is the maximum over the scales.

scikit-image truncates its kernels at 100 standard deviations when a sigma is <= 1 (8 above),
so at sigma = 1 every pass is 143 taps long. The terms beyond 8 standard deviations are below
1e-14 of the kernel's sum, so we truncate at 8 for every sigma: 13 taps at sigma = 1, the same
response (bit for bit on our fields; tests compare with scikit-image), ~7x faster.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

TRUNCATE = 8.0


def _hessian(field: np.ndarray, sigma: float, mode: str):
    """(H_rr, H_rc, H_cc) of ``field`` (H, W) at scale ``sigma`` (float32)."""
    g = lambda a, order: ndimage.gaussian_filter(a, sigma / math.sqrt(2), order=order,  # noqa: E731
                                                 mode=mode, truncate=TRUNCATE)
    d_r, d_c = g(field, (1, 0)), g(field, (0, 1))
    return g(d_r, (1, 0)), g(d_r, (0, 1)), g(d_c, (0, 1))


def sato_tubeness(field: np.ndarray, sigmas=(1.0, 2.0), *, black_ridges: bool = False,
                  mode: str = "reflect") -> np.ndarray:
    """Sato's multi-scale tubeness of a 2-D field.

    field : (H, W) float; sigmas : ridge scales in pixels; black_ridges : find dark ridges
    (valleys) instead of bright ones; mode : border handling (scipy.ndimage) -> (H, W) float32,
    >= 0, in the field's units (sigma²-normalised second derivatives).
    """
    a = np.asarray(field, np.float32)
    if a.ndim != 2:
        raise ValueError(f"sato_tubeness: expected a 2-D field, got shape {a.shape}")
    if not black_ridges:
        a = -a
    out = np.zeros_like(a)
    for sigma in sigmas:
        rr, rc, cc = _hessian(a, float(sigma), mode)
        # the larger eigenvalue of [[rr, rc], [rc, cc]], as scikit-image writes it
        top = (rr + cc) / 2 + np.sqrt(rc ** 2 + ((rr - cc) / 2) ** 2)
        np.maximum(out, np.float32(sigma) ** 2 * np.maximum(top, 0), out=out)
    return out
