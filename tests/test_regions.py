"""Thesis 4.2 sub-regions: partition, soft masks summing to 1, the gradient across boundaries."""

import numpy as np
import pytest
from scipy.ndimage import binary_erosion

from facedetail.errors import InputError
from facedetail.synthesis.regions import (
    REGION_MARKERS,
    REGION_SEEDS,
    REGIONS,
    RegionBlender,
    blend_regions,
    ramp_weights,
    region_labels,
    region_marker_indices,
    region_weight_maps,
)

# A plausible face layout in UV (u right, v up; "_l" at u > 0.5) for the head_api marker ids.
FACE_UV = {
    "forehead_l": (0.62, 0.85), "forehead_c": (0.50, 0.87), "forehead_r": (0.38, 0.85), "glabella": (0.50, 0.72),
    "brow_inner_l": (0.56, 0.70), "brow_outer_l": (0.68, 0.71), "brow_inner_r": (0.44, 0.70), "brow_outer_r": (0.32, 0.71),
    "eye_outer_l": (0.67, 0.63), "eye_inner_l": (0.56, 0.63), "eye_inner_r": (0.44, 0.63), "eye_outer_r": (0.33, 0.63),
    "cheekbone_l": (0.68, 0.55), "cheekbone_r": (0.32, 0.55), "cheek_l": (0.66, 0.42), "cheek_r": (0.34, 0.42),
    "nose_tip": (0.50, 0.50), "nose_wing_l": (0.55, 0.47), "nose_wing_r": (0.45, 0.47),
    "mouth_corner_l": (0.57, 0.35), "mouth_corner_r": (0.43, 0.35), "lip_upper": (0.50, 0.38), "lip_lower": (0.50, 0.32),
    "chin": (0.50, 0.20), "jaw_l": (0.66, 0.25), "jaw_r": (0.34, 0.25),
}
IDS = tuple(FACE_UV)
UV = np.array([FACE_UV[i] for i in IDS])
T = 256


def _texel(u, v):
    return int(v * T), int(u * T)  # (row, col): row 0 is v = 0


def _max_gradient(img):
    gy, gx = np.gradient(img.astype(np.float64))
    return np.hypot(gx, gy)


def test_tables_cover_the_eight_regions_and_known_markers():
    assert len(REGIONS) == 8
    assert tuple(REGION_SEEDS) == REGIONS and tuple(REGION_MARKERS) == REGIONS
    idx = region_marker_indices(IDS)
    assert all(len(v) >= 4 for v in idx.values())
    assert {IDS[i] for v in idx.values() for i in v} == set(IDS)  # every marker drives some region
    with pytest.raises(InputError, match="not among the marker ids"):
        region_marker_indices(IDS[:-1])


def test_partition_puts_markers_in_their_regions():
    labels = region_labels(UV, IDS, T)
    expect = {"forehead_l": "forehead_l", "forehead_r": "forehead_r", "eye_inner_l": "eye_l",
              "eye_outer_r": "eye_r", "nose_tip": "nose", "glabella": "nose", "cheek_l": "cheek_l",
              "cheek_r": "cheek_r", "chin": "mouth_chin", "lip_upper": "mouth_chin"}
    for marker, region in expect.items():
        assert REGIONS[labels[_texel(*FACE_UV[marker])]] == region, marker
    assert set(np.unique(labels)) == set(range(8))


def test_weights_sum_to_one_and_hard_partition_is_one_hot():
    labels = region_labels(UV, IDS, T)
    hard = region_weight_maps(UV, IDS, T, ramp_width=0.0)
    assert hard.shape == (8, T, T) and hard.dtype == np.float32
    np.testing.assert_array_equal(hard, (labels[None] == np.arange(8)[:, None, None]).astype(np.float32))
    soft = region_weight_maps(UV, IDS, T, ramp_width=0.04)
    assert np.abs(soft.sum(axis=0) - 1).max() < 1e-6
    assert soft.min() >= 0 and soft.max() <= 1
    mask = np.zeros((T, T), bool)
    mask[40:220, 60:200] = True
    masked = region_weight_maps(UV, IDS, T, ramp_width=0.04, mask=mask)
    assert np.abs(masked.sum(axis=0)[mask] - 1).max() < 1e-6 and (masked[:, ~mask] == 0).all()


def test_straight_boundary_ramp_is_linear_over_its_width():
    labels = np.zeros((16, 64), np.int64)
    labels[:, 32:] = 1  # boundary between columns 31 and 32
    images = np.zeros((2, 16, 64, 1), np.float32)
    images[1] = 1.0  # two constant images
    hard = blend_regions(images, ramp_weights(labels, 2, 0))[..., 0]
    assert np.abs(np.diff(hard, axis=1)).max() == 1.0  # a step
    for R in (4, 8, 10):
        soft = blend_regions(images, ramp_weights(labels, 2, R))[..., 0]
        steps = np.diff(soft[0])
        assert np.abs(steps).max() == pytest.approx(1.0 / R, abs=1e-6)  # the gradient drops by R
        # exactly the linear ramp of width R centred on the boundary (x = 31.5), at texel centres
        ramp = np.clip(0.5 + (np.arange(64) - 31.5) / R, 0.0, 1.0)
        np.testing.assert_allclose(soft, np.broadcast_to(ramp, soft.shape), atol=1e-6)


def test_gradient_across_face_region_boundaries_drops_by_the_ramp_width():
    hard = region_weight_maps(UV, IDS, T, ramp_width=0.0)
    for R in (6, 12):
        soft = region_weight_maps(UV, IDS, T, ramp_width=R / T)
        two = binary_erosion((soft > 0).sum(axis=0) <= 2, np.ones((3, 3)))  # away from junctions
        for k in range(8):
            images = np.zeros((8, T, T, 1), np.float32)
            images[k] = 1.0  # region k's image 1, every other 0: the blend is w_k
            step = np.abs(np.diff(blend_regions(images, hard)[..., 0], axis=1)).max()
            g = _max_gradient(blend_regions(images, soft)[..., 0])
            assert step == 1.0
            # measured: 1.02-1.03 / R along boundaries (EDT discretisation at slanted ones) ...
            assert 0.95 / R <= g[two].max() <= 1.1 / R, (REGIONS[k], R, g[two].max() * R)
            # ... and at most 1.74 / R at junctions of three regions, where the ramps overlap
            assert g.max() <= 2.0 / R, (REGIONS[k], R, g.max() * R)


def test_region_blender_equals_blending_full_region_images():
    rng = np.random.default_rng(0)
    weights = region_weight_maps(UV, IDS, 64, ramp_width=0.05)
    protos = rng.uniform(0, 1, (5, 64, 64, 3)).astype(np.float32)
    W = rng.dirichlet(np.ones(5), size=8)
    W[W < 0.15] = 0.0  # sparse, like the QP's weights
    W /= W.sum(axis=1, keepdims=True)
    per_region = np.einsum("km,mijc->kijc", W, protos).astype(np.float32)
    expected = blend_regions(per_region, weights)
    np.testing.assert_allclose(RegionBlender(weights).blend(protos, W), expected, atol=1e-5)
    # all regions with the same weights: the plain prototype blend
    same = np.tile(W[:1], (8, 1))
    np.testing.assert_allclose(RegionBlender(weights).blend(protos, same), np.einsum("m,mijc->ijc", W[0], protos), atol=1e-5)


def test_bad_region_inputs():
    with pytest.raises(InputError, match=r"regions\.marker_uv"):
        region_labels(UV[:-1], IDS, T)
    with pytest.raises(InputError, match=r"regions\.labels"):
        ramp_weights(np.full((4, 4), 3), 2, 1)
    with pytest.raises(InputError, match=r"regions\.ramp_width"):
        ramp_weights(np.zeros((4, 4), int), 2, -1)
    with pytest.raises(InputError, match=r"regions\.per_region_images"):
        blend_regions(np.zeros((8, 4, 4, 3)), np.zeros((8, 4, 5)))
    with pytest.raises(InputError, match=r"regions\.W"):
        RegionBlender(np.ones((8, 4, 4))).blend(np.zeros((3, 4, 4, 1)), np.ones((8, 2)))


def test_region_maps_are_computed_once_per_input_and_shared_read_only():
    from facedetail.synthesis.regions import ramp_weights, region_labels

    mask = np.zeros((T, T), bool)
    mask[T // 8:-T // 8, T // 8:-T // 8] = True
    a = region_weight_maps(UV, IDS, T, ramp_width=0.04, mask=mask)
    assert region_weight_maps(UV, IDS, T, ramp_width=0.04, mask=mask.copy()) is a
    assert not a.flags.writeable
    np.testing.assert_array_equal(                 # what it caches is what it would compute
        a, ramp_weights(region_labels(UV, IDS, T), 8, 0.04 * T, mask))
    other = mask.copy()
    other[T // 2, T // 2] = False
    b = region_weight_maps(UV, IDS, T, ramp_width=0.04, mask=other)
    assert b is not a and b[:, T // 2, T // 2].sum() == 0
    assert region_weight_maps(UV, IDS, T, ramp_width=0.05, mask=mask) is not a
