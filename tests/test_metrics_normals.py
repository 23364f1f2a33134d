"""Angular errors of normals and NDMs, their summary, and the NDM scale bands."""

import json

import numpy as np
import pytest
from scipy.ndimage import binary_erosion, gaussian_filter
from scipy.spatial.transform import Rotation

from facedetail.errors import InputError
from validation.scoring.metrics_normals import (
    angular_error_deg,
    angular_stats,
    ndm_angular_error_deg,
    ndm_band_errors_deg,
    split_by_scale,
)


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _rotated(v: np.ndarray, axis: np.ndarray, angle_deg: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(np.radians(angle_deg)[:, None] * axis).apply(v)


def test_angular_error_recovers_known_angles_including_tiny_and_near_180():
    rng = np.random.default_rng(0)
    n = 200
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    axis = np.cross(v, rng.normal(size=(n, 3)))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angles = np.concatenate([[1e-7, 1e-5, 0.01, 179.99, 179.9999], rng.uniform(0, 180, n - 5)])
    w = _rotated(v, axis, angles) * rng.uniform(0.1, 10, (n, 1))  # scale must not matter
    err = angular_error_deg(v * 3.0, w)
    assert err.shape == (n,) and err.dtype == np.float64
    np.testing.assert_allclose(err, angles, rtol=1e-7, atol=1e-9)
    # arccos loses the tiny angles the atan2 form keeps
    naive = np.degrees(np.arccos(np.clip(np.sum(v * w / np.linalg.norm(w, axis=1, keepdims=True),
                                                axis=1), -1, 1)))
    assert abs(naive[0] - 1e-7) > 1e-7 and abs(err[0] - 1e-7) < 1e-12


def test_angular_error_broadcasts_over_images():
    a = np.zeros((4, 5, 3))
    a[..., 2] = 1
    b = np.array([0.0, np.sin(np.radians(30)), np.cos(np.radians(30))])
    err = angular_error_deg(a, b)
    assert err.shape == (4, 5)
    np.testing.assert_allclose(err, 30.0, atol=1e-12)


def test_angular_error_refuses_zero_and_nan_vectors():
    good = np.array([[0.0, 0, 1], [0, 1, 0]])
    with pytest.raises(InputError, match="b: 1 of 2 vectors are zero-length"):
        angular_error_deg(good, np.array([[0.0, 0, 1], [0, 0, 0]]))
    with pytest.raises(InputError, match="a: 1 of 2"):
        angular_error_deg(np.array([[np.nan, 0, 1], [0, 1, 0]]), good)
    with pytest.raises(InputError, match=r"expected \(\.\.\., 3\)"):
        angular_error_deg(np.zeros((3, 2)), np.zeros((3, 2)))


def test_angular_stats_hand_computed():
    s = angular_stats(np.arange(1.0, 11.0))  # 1, 2, ..., 10 degrees
    assert s["count"] == 10
    assert s["mean"] == pytest.approx(5.5) and s["median"] == pytest.approx(5.5)
    assert s["rms"] == pytest.approx(np.sqrt(38.5))  # mean of k² for k = 1..10 is 38.5
    assert s["p90"] == pytest.approx(9.1)            # order statistic 8.1 (0-based), interpolated
    assert (s["under_5deg"], s["under_10deg"], s["under_20deg"]) == (0.4, 0.9, 1.0)  # strictly below
    assert set(s) == {"mean", "median", "rms", "p90", "under_5deg", "under_10deg", "under_20deg",
                      "count"}


def test_angular_stats_empty_is_count_zero_and_json_safe():
    s = angular_stats(np.zeros(0))
    assert s == {"count": 0}
    json.dumps(s, allow_nan=False)
    with pytest.raises(InputError, match="err_deg: expected finite"):
        angular_stats(np.array([1.0, np.nan]))


def test_ndm_error_zero_for_true_ndm_and_equals_expression_change_for_zero_ndm():
    rng = np.random.default_rng(1)
    n_neu = _unit_rows(rng.normal(size=(50, 3)))
    axis = _unit_rows(np.cross(n_neu, [0.3, 0.2, 0.9]))
    change = rng.uniform(0, 25, 50)
    n_exp = _rotated(n_neu, axis, change)
    ndm_true = n_exp - n_neu                       # NDM = NM_exp - NM_neu (thesis §3.3)
    np.testing.assert_allclose(ndm_angular_error_deg(n_neu, ndm_true, n_exp), 0, atol=1e-6)
    # a method that finds no detail at all (NDM = 0) is off by the whole change of the normal
    np.testing.assert_allclose(ndm_angular_error_deg(n_neu, np.zeros_like(n_neu), n_exp), change,
                               rtol=1e-9, atol=1e-9)
    # an NDM whose detailed normal is off by a known 3° about another axis
    axis2 = _unit_rows(np.cross(n_exp, axis))
    off = _rotated(n_exp, axis2, np.full(50, 3.0))
    np.testing.assert_allclose(ndm_angular_error_deg(n_neu, off - n_neu, n_exp), 3.0, rtol=1e-9)


def _blob_mask(t: int) -> np.ndarray:
    yy, xx = np.mgrid[:t, :t]
    return ((xx - 30) ** 2 + (yy - 28) ** 2 < 22 ** 2) & ~((xx > 35) & (yy < 20))


def test_split_constant_inside_mask_is_all_coarse_even_at_the_edge():
    t = 64
    mask = _blob_mask(t)
    ndm = np.zeros((t, t, 3), np.float32)
    ndm[mask] = (0.1, -0.2, 0.05)
    ndm[~mask] = (5.0, 5.0, 5.0)                  # garbage outside must not leak in
    coarse, fine = split_by_scale(ndm, mask, sigma_px=3.0)
    assert coarse.dtype == np.float32 and coarse.shape == (t, t, 3)
    np.testing.assert_allclose(coarse[mask], np.broadcast_to([0.1, -0.2, 0.05], (mask.sum(), 3)),
                               atol=1e-6)
    np.testing.assert_allclose(fine[mask], 0, atol=1e-6)
    assert not coarse[~mask].any() and not fine[~mask].any()
    # an unnormalised blur of the masked field would lose about half the value at the edge
    plain = gaussian_filter(np.where(mask, 0.1, 0.0), 3.0, mode="constant")
    assert (0.1 - plain[mask]).max() > 0.04


@pytest.mark.parametrize("freq", [1 / 32, 1 / 16, 1 / 8, 1 / 4])
def test_split_sinusoid_follows_the_gaussian_transfer_function(freq):
    t, sigma = 128, 2.0
    x = np.arange(t)[None, :].repeat(t, 0)
    wave = np.sin(2 * np.pi * freq * x)
    ndm = np.stack([wave, 0.5 * wave, np.zeros_like(wave)], axis=2).astype(np.float32)
    coarse, fine = split_by_scale(ndm, np.ones((t, t), bool), sigma)
    keep = np.exp(-2 * np.pi ** 2 * sigma ** 2 * freq ** 2)   # Fourier transform of a Gaussian
    inner = (slice(20, -20), slice(20, -20))                 # away from the image border
    np.testing.assert_allclose(coarse[inner][..., 0], keep * wave[inner], atol=1e-4)
    np.testing.assert_allclose(fine[inner][..., 1], 0.5 * (1 - keep) * wave[inner], atol=1e-4)
    np.testing.assert_allclose(coarse + fine, ndm, atol=1e-6)


def test_split_rejects_bad_input():
    with pytest.raises(InputError, match="mask: expected a bool array of shape"):
        split_by_scale(np.zeros((8, 8, 3)), np.ones((8, 7), bool), 2.0)
    with pytest.raises(InputError, match="sigma_px"):
        split_by_scale(np.zeros((8, 8, 3)), np.ones((8, 8), bool), 0.0)
    bad = np.zeros((8, 8, 3))
    bad[2, 2] = np.nan
    with pytest.raises(InputError, match="ndm: non-finite"):
        split_by_scale(bad, np.ones((8, 8), bool), 2.0)


def test_band_errors_separate_missing_wrinkles_from_coarse_errors():
    t, sigma = 64, 3.0
    mask = _blob_mask(t)
    yy, xx = np.mgrid[:t, :t] / t
    n_neu = np.dstack([0.2 * (xx - 0.5), 0.1 * (yy - 0.5), np.ones_like(xx)])
    n_neu /= np.linalg.norm(n_neu, axis=2, keepdims=True)
    coarse_field = np.dstack([0.15 * yy, -0.1 * xx, np.zeros_like(xx)])
    wrinkles = np.dstack([np.zeros_like(xx), 0.05 * np.sin(2 * np.pi * xx * t / 3), np.zeros_like(xx)])
    ndm_true = (coarse_field + wrinkles).astype(np.float32)

    # 3σ away from the mask's edge the bands separate cleanly; nearer the edge the truncated
    # window leaks a few percent of the wrinkle pattern into the coarse band (documented)
    inner = binary_erosion(mask, iterations=int(3 * sigma))[mask]
    assert inner.sum() > 300

    # a method with the right coarse change and no wrinkles: error in the fine band only
    err = ndm_band_errors_deg(n_neu, coarse_field, ndm_true, mask, sigma)
    assert err["coarse"].shape == (mask.sum(),)
    assert err["coarse"][inner].max() < 0.01 and np.median(err["coarse"]) < 0.02
    c_true, _ = split_by_scale(ndm_true, mask, sigma)
    expected_fine = angular_error_deg((n_neu + c_true)[mask], (n_neu + ndm_true)[mask])
    np.testing.assert_allclose(err["fine"][inner], expected_fine[inner], atol=0.01)
    assert np.median(err["fine"]) > 1.0

    # the right wrinkles, the coarse change missing: error in the coarse band only
    err = ndm_band_errors_deg(n_neu, wrinkles, ndm_true, mask, sigma)
    assert err["fine"][inner].max() < 0.01 and np.median(err["fine"]) < 0.05
    assert np.median(err["coarse"]) > 1.0


def test_split_edge_leak_of_a_wrinkle_pattern_is_small():
    t, sigma = 64, 3.0
    mask = _blob_mask(t)
    x = np.arange(t)[None, :].repeat(t, 0)
    ndm = np.zeros((t, t, 3), np.float32)
    ndm[..., 1] = 0.05 * np.sin(2 * np.pi * x / 3)     # fully removed by G_3 in open space
    coarse, _ = split_by_scale(ndm, mask, sigma)
    leak = np.abs(coarse[..., 1]) / 0.05
    inner = binary_erosion(mask, iterations=int(3 * sigma))
    assert leak[inner].max() < 0.002
    assert leak[mask].max() < 0.1, f"edge leak {leak[mask].max():.3f} of the amplitude"
