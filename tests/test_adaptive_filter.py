"""Thesis Sec. 3.4 on a synthetic NDM: two sharp wrinkle grooves plus sensor-like noise."""

import numpy as np
import pytest

from facedetail.acquisition.adaptive_filter import (
    adaptive_gaussian,
    normalized_gaussian,
    wrinkle_mask,
)
from facedetail.errors import InputError

S, WIDTH = 128, 1.5
TROUGHS = (40.3, 84.6)


def _ndm(noise=0.03, seed=0):
    """Clean and noisy NDMs of grooves along y (Gaussian troughs, depth 1.5 px) on a flat face."""
    xx = np.mgrid[0:S, 0:S][1].astype(np.float64)
    offs = np.stack([xx - t for t in TROUGHS])
    s = offs[np.argmin(np.abs(offs), axis=0), np.arange(S)[:, None], np.arange(S)[None, :]]
    hx = 1.5 * s / WIDTH ** 2 * np.exp(-s ** 2 / (2 * WIDTH ** 2))
    n = np.stack([hx, np.zeros_like(hx), -np.ones_like(hx)], axis=2)
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    clean = (n - [0.0, 0.0, -1.0]).astype(np.float32)
    noisy = clean + np.random.default_rng(seed).normal(0, noise, clean.shape).astype(np.float32)
    mask = np.ones((S, S), bool)
    mask[:, :6] = False
    mask[-5:, :] = False
    return clean, noisy, mask, np.abs(s)


def test_wrinkle_mask_finds_the_grooves():
    _, noisy, mask, dist = _ndm()
    wm = wrinkle_mask(noisy, mask)
    groove, far = (dist < 2 * WIDTH) & mask, (dist > 8) & mask
    recall, false_pos = wm[groove].mean(), wm[far].mean()
    # Measured: recall 1.0, false positives 0.0 (threshold 0.05, noise 0.03 per channel).
    assert recall > 0.95 and false_pos < 0.02, (recall, false_pos)
    assert not wm[~mask].any()


def test_adaptive_filter_smooths_away_and_keeps_the_groove():
    clean, noisy, mask, dist = _ndm()
    wm = wrinkle_mask(noisy, mask)
    adaptive = adaptive_gaussian(noisy, mask, wm)
    uniform = adaptive_gaussian(noisy, mask, np.zeros_like(mask))      # 9 x 9 everywhere
    far, groove = (dist > 8) & mask, (dist < 2 * WIDTH) & mask
    std = lambda a: (a - clean)[far].std()                              # noqa: E731
    rms = lambda a: np.sqrt(((a - clean)[groove] ** 2).sum(axis=1).mean())  # noqa: E731
    msg = (f"noise std away: raw {std(noisy):.4f}, adaptive {std(adaptive):.4f}; groove rms: "
           f"raw {rms(noisy):.4f}, adaptive {rms(adaptive):.4f}, uniform 9x9 {rms(uniform):.4f}")
    # Measured: std 0.0300 -> 0.0051; groove rms 0.083 (adaptive) vs 0.237 (uniform 9 x 9).
    assert std(adaptive) < 0.25 * std(noisy), msg
    assert rms(adaptive) < 0.5 * rms(uniform), msg
    assert adaptive.dtype == np.float32 and np.all(adaptive[~mask] == 0)


def test_masked_out_pixels_do_not_bleed_in():
    _, noisy, mask, _ = _ndm()
    wm = wrinkle_mask(noisy, mask)
    garbage = noisy.copy()
    garbage[~mask] = 100.0
    a = adaptive_gaussian(noisy, mask, wm)
    b = adaptive_gaussian(garbage, mask, wm)
    assert np.abs(a - b).max() < 1e-6


def test_normalized_gaussian_keeps_a_constant_at_the_mask_edge():
    v = np.full((20, 20, 3), 0.25)
    m = np.zeros((20, 20), bool)
    m[5:15, 3:12] = True
    out = normalized_gaussian(v, m, 9)
    assert np.allclose(out[m], 0.25)


def test_image_kind_finds_dark_grooves():
    _, _, mask, dist = _ndm()
    img = np.repeat((0.6 - 0.3 * np.exp(-dist ** 2 / (2 * WIDTH ** 2)))[..., None], 3, axis=2)
    wm = wrinkle_mask(img.astype(np.float32), mask, kind="image", threshold=0.05)
    assert wm[(dist < 2 * WIDTH) & mask].mean() > 0.95 and wm[(dist > 8) & mask].mean() < 0.02


@pytest.mark.parametrize("call, match", [
    (lambda n, m: adaptive_gaussian(n[..., :2], m, m), "ndm"),
    (lambda n, m: adaptive_gaussian(n, m[:5], m), "mask"),
    (lambda n, m: adaptive_gaussian(n, m, m, small=4), "odd"),
    (lambda n, m: adaptive_gaussian(np.where(m[..., None], np.nan, n), m, m), "NaN"),
    (lambda n, m: wrinkle_mask(n, m.astype(int)), "mask"),
    (lambda n, m: wrinkle_mask(n, m, kind="x"), "kind"),
])
def test_bad_input(call, match):
    _, noisy, mask, _ = _ndm()
    with pytest.raises(InputError, match=match):
        call(noisy, mask)
