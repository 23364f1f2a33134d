"""Post-processing of normal difference maps (thesis Sec. 3.4): an adaptive Gaussian filter.

"Around the wrinkle region, we select the 3-by-3 filter mask. In other regions, a larger mask
filter will be used." The wrinkle region comes from a ridge filter (Sato's tubeness,
:func:`facedetail.acquisition.ridges.sato_tubeness`: scikit-image's ``sato`` with short kernels);
the filtering is a *normalised* convolution (the blurred masked values divided by the blurred mask),
so pixels outside the mask never bleed into the result, and the kernels are OpenCV's Gaussian
of the given size (sigma = 0.3 ((k - 1)/2 - 1) + 0.8: 0.8 px for 3 x 3, 1.7 px for 9 x 9).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from facedetail.acquisition.ridges import sato_tubeness
from facedetail.errors import InputError


def _fill_outside(field: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Outside the mask, the value of the nearest mask pixel (so the mask's edge is no ridge)."""
    if mask.all():
        return field
    _, (iy, ix) = ndimage.distance_transform_edt(~mask, return_indices=True)
    return field[iy, ix]


def _bounding_box(mask: np.ndarray, margin: int) -> tuple[slice, slice]:
    """Rows and columns of the mask's bounding box grown by ``margin`` (clipped to the image)."""
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    return (slice(max(rows[0] - margin, 0), rows[-1] + margin + 1),
            slice(max(cols[0] - margin, 0), cols[-1] + margin + 1))


def wrinkle_mask(image_or_ndm, mask, *, sigmas=(1.0, 2.0), threshold: float = 0.05,
                 kind: str | None = None, dilate_px: int | None = None) -> np.ndarray:
    """Pixels near wrinkles.

    image_or_ndm : (H, W, 3) NDM (``kind="ndm"``, the default for 3 channels) or linear RGB image
    (``kind="image"``), or (H, W) scalar field; mask : (H, W) bool;
    sigmas : ridge scales in pixels (about the wrinkles' half widths);
    threshold : on Sato's response, in the field's units: for an NDM the field is ``|NDM|`` (a
        wrinkle's tilt, e.g. 0.05 for about 3 degrees); for an image it is the intensity divided by
        its median in the mask, with dark ridges (the grooves' shading);
    dilate_px : grow the ridges by this many pixels (default ``ceil(2 max(sigmas))``) so the whole
        wrinkle, both flanks and trough, is covered -> (H, W) bool, within the mask.
    """
    a = np.asarray(image_or_ndm)
    m = np.asarray(mask)
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] != 3):
        raise InputError(None, "image_or_ndm", f"expected (H, W) or (H, W, 3), got {a.shape}")
    if m.shape != a.shape[:2] or m.dtype != bool:
        raise InputError(None, "mask", f"expected {a.shape[:2]} bool, got {m.shape} {m.dtype}")
    if not m.any():
        return np.zeros(m.shape, bool)
    if not np.all(np.isfinite(a[m])):
        raise InputError(None, "image_or_ndm", "contains NaN or infinity inside the mask")
    kind = kind or ("ndm" if a.ndim == 3 else "field")
    if kind == "ndm":
        field, black = np.linalg.norm(a.astype(np.float64), axis=2), False
    elif kind == "image":
        I = a.astype(np.float64).mean(axis=2) if a.ndim == 3 else a.astype(np.float64)
        med = np.median(I[m])
        if med <= 0:
            raise InputError(None, "image_or_ndm", "image is black inside the mask")
        field, black = I / med, True
    elif kind == "field":
        field, black = a.astype(np.float64), False
    else:
        raise InputError(None, "kind", f"expected 'ndm', 'image' or 'field', got {kind!r}")
    # Sato's filter is local (Gaussian derivatives truncated at 4 sigma): run it on the mask's
    # bounding box with that margin, which gives the same response inside the mask
    box = _bounding_box(m, int(np.ceil(4 * max(sigmas))) + 2)
    sub_m = m[box]
    sub_field = _fill_outside(np.where(sub_m, field[box], 0.0), sub_m).astype(np.float32)
    resp = np.zeros(m.shape, np.float32)
    resp[box] = sato_tubeness(sub_field, sigmas, black_ridges=black, mode="reflect")
    ridges = (resp > threshold) & m
    r = int(np.ceil(2 * max(sigmas))) if dilate_px is None else int(dilate_px)
    if r > 0:
        ridges = cv2.dilate(ridges.astype(np.uint8), cv2.getStructuringElement(
            cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))) > 0
    return ridges & m


def normalized_gaussian(values: np.ndarray, mask: np.ndarray, ksize: int) -> np.ndarray:
    """Gaussian (OpenCV kernel of size ksize) of ``values`` (H, W, C) over mask pixels only,
    (H, W, C) float64; 0 where no mask pixel is in reach."""
    g = cv2.getGaussianKernel(int(ksize), 0)
    blur = lambda a: cv2.sepFilter2D(a, cv2.CV_64F, g, g, borderType=cv2.BORDER_CONSTANT)  # noqa: E731
    w = mask.astype(np.float64)
    den = blur(w)
    num = np.stack([blur(values[..., k] * w) for k in range(values.shape[2])], axis=2)
    return np.where(den[..., None] > 1e-12, num / np.maximum(den, 1e-12)[..., None], 0.0)


def adaptive_gaussian(ndm, mask, wrinkles, *, small: int = 3, large: int = 9,
                      iterations: int = 1) -> np.ndarray:
    """Adaptive Gaussian filter of an NDM (thesis Sec. 3.4).

    ndm : (H, W, 3) float32 raw NDM; mask : (H, W) bool valid pixels; wrinkles : (H, W) bool where
    the small kernel is used; small, large : odd kernel sizes; iterations : times it is applied
    -> (H, W, 3) float32, 0 outside the mask. Never renormalised.
    """
    v = np.asarray(ndm)
    m, wr = np.asarray(mask), np.asarray(wrinkles)
    if v.ndim != 3 or v.shape[2] != 3:
        raise InputError(None, "ndm", f"expected (H, W, 3), got {v.shape}")
    for name, b in (("mask", m), ("wrinkles", wr)):
        if b.shape != v.shape[:2] or b.dtype != bool:
            raise InputError(None, name, f"expected {v.shape[:2]} bool, got {b.shape} {b.dtype}")
    for name, k in (("small", small), ("large", large)):
        if int(k) != k or k < 1 or k % 2 == 0:
            raise InputError(None, name, f"expected an odd kernel size, got {k}")
    if not np.all(np.isfinite(v[m])):
        raise InputError(None, "ndm", "contains NaN or infinity inside the mask")
    out = np.where(m[..., None], v, 0).astype(np.float64)
    for _ in range(int(iterations)):
        out = np.where(wr[..., None], normalized_gaussian(out, m, small),
                       normalized_gaussian(out, m, large))
        out = np.where(m[..., None], out, 0.0)
    return out.astype(np.float32)
