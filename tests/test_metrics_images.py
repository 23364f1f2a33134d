"""Masked PSNR, SSIM and CIEDE2000 against hand-computed cases, scikit-image and Sharma et al."""

import warnings

import numpy as np
import pytest
from skimage import color
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from facedetail.errors import InputError
from facedetail.formats.images import linear_to_srgb
from validation.scoring.metrics_images import (
    ciede2000_masked,
    linear_srgb_to_lab,
    psnr,
    ssim_masked,
)

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import colour


def _images(seed=0, shape=(40, 48, 3)):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.1, 0.8, shape)
    mask = np.zeros(shape[:2], bool)
    mask[5:30, 8:40] = True
    return a, mask


def test_psnr_of_a_constant_offset_inside_the_mask():
    a, mask = _images()
    b = a + 0.1                       # MSE = 0.01 -> PSNR = 10 log10(1 / 0.01) = 20 dB
    b[~mask] = 5.0                    # differences outside the mask do not count
    assert psnr(a, b, mask, data_range=1.0) == pytest.approx(20.0, abs=1e-9)
    assert psnr(a, b, mask, data_range=2.0) == pytest.approx(20.0 + 20 * np.log10(2), abs=1e-9)
    assert psnr(a, a, mask, data_range=1.0) == np.inf


def test_psnr_matches_scikit_image_on_the_masked_pixels():
    a, mask = _images(1)
    b = a + np.random.default_rng(2).normal(0, 0.03, a.shape)
    ref = peak_signal_noise_ratio(a[mask], b[mask], data_range=1.0)
    assert psnr(a, b, mask, 1.0) == pytest.approx(ref, rel=1e-12)
    full = np.ones(mask.shape, bool)
    assert psnr(a, b, full, 1.0) == pytest.approx(peak_signal_noise_ratio(a, b, data_range=1.0))


def test_ssim_equals_scikit_image_mean_over_its_own_valid_region():
    a, _ = _images(3)
    b = np.clip(a + np.random.default_rng(4).normal(0, 0.05, a.shape), 0, 1)
    mssim = structural_similarity(a, b, data_range=1.0, channel_axis=-1)
    pad = (7 - 1) // 2                # scikit-image averages the map without this border
    inner = np.zeros(a.shape[:2], bool)
    inner[pad:-pad, pad:-pad] = True
    assert ssim_masked(a, b, inner, data_range=1.0) == pytest.approx(mssim, rel=1e-12)
    assert 0.2 < mssim < 0.99         # a real, imperfect match


def test_ssim_is_one_where_both_images_agree_within_the_window():
    a, mask = _images(5)
    b = a.copy()
    b[:, 44:] = 0.0                   # differ only far (> window radius) from the mask
    assert ssim_masked(a, b, mask, data_range=1.0) == pytest.approx(1.0, abs=1e-12)
    gray = ssim_masked(a[..., 0], b[..., 0], mask, data_range=1.0)
    assert gray == pytest.approx(1.0, abs=1e-12)


def test_ciede2000_of_identical_images_is_zero():
    a, mask = _images(6)
    s = ciede2000_masked(a, a, mask)
    assert s == {"count": int(mask.sum()), "mean": 0.0, "median": 0.0, "p90": 0.0}


# Sharma, Wu & Dalal (2005), "The CIEDE2000 color-difference formula: implementation notes,
# supplementary test data, and mathematical observations", Table 1, pairs 1, 2, 3, 7, 17, 25.
SHARMA_PAIRS = [
    ((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
    ((50.0, 3.1571, -77.2803), (50.0, 0.0, -82.7485), 2.8615),
    ((50.0, 2.8361, -74.0200), (50.0, 0.0, -82.7485), 3.4412),
    ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
    ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492),
    ((60.2574, -34.0099, 36.2677), (60.4626, -34.1751, 39.4387), 1.2644),
]


def _lab_to_linear_srgb(lab):
    """Exact inverse of the conversion under test (colour's sRGB XYZ->RGB matrix is the rounded
    published one, not the inverse of its RGB->XYZ matrix: 0.004 L*a*b* off after a round trip)."""
    xyz = colour.Lab_to_XYZ(np.asarray(lab, float), np.array([0.3127, 0.3290]))
    return np.linalg.solve(colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ, xyz)


def test_ciede2000_reproduces_sharma_2005_pairs_through_linear_rgb():
    a = np.array([[_lab_to_linear_srgb(p[0]) for p in SHARMA_PAIRS]])   # (1, 6, 3)
    b = np.array([[_lab_to_linear_srgb(p[1]) for p in SHARMA_PAIRS]])
    published = np.array([p[2] for p in SHARMA_PAIRS])
    np.testing.assert_allclose(linear_srgb_to_lab(a)[0], [p[0] for p in SHARMA_PAIRS], atol=1e-9)
    for i, de in enumerate(published):
        one = np.zeros((1, len(published)), bool)
        one[0, i] = True
        s = ciede2000_masked(a, b, one)
        assert s["count"] == 1
        assert s["mean"] == pytest.approx(de, abs=5e-5), f"pair {i}: {s['mean']} vs {de}"


def test_ciede2000_agrees_with_scikit_image_on_random_images():
    a, mask = _images(7)
    b = np.clip(a + np.random.default_rng(8).normal(0, 0.04, a.shape), 0, 1)
    lab_a = color.rgb2lab(linear_to_srgb(a).astype(np.float64))
    lab_b = color.rgb2lab(linear_to_srgb(b).astype(np.float64))
    np.testing.assert_allclose(linear_srgb_to_lab(a), lab_a, atol=0.03)  # matrices differ slightly
    ref = color.deltaE_ciede2000(lab_a, lab_b)[mask]
    s = ciede2000_masked(a, b, mask)
    assert s["mean"] == pytest.approx(ref.mean(), abs=0.01)
    assert s["median"] == pytest.approx(np.median(ref), abs=0.01)
    assert s["p90"] == pytest.approx(np.percentile(ref, 90), abs=0.02)
    assert s["mean"] > 1.0


def test_image_metrics_reject_bad_input():
    a, mask = _images()
    with pytest.raises(InputError, match="mask: no pixel"):
        psnr(a, a, np.zeros_like(mask), 1.0)
    with pytest.raises(InputError, match="mask: expected a bool array"):
        ssim_masked(a, a, mask.astype(int), 1.0)
    with pytest.raises(InputError, match="b: expected two"):
        ciede2000_masked(a, a[:, :10], mask)
    bad = a.copy()
    bad[10, 10, 0] = np.nan
    with pytest.raises(InputError, match="a: non-finite"):
        psnr(bad, a, mask, 1.0)
