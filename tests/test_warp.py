"""Beier–Neely feature-based warping: identity, rigid motions against cv2.warpAffine, lines."""

import cv2
import numpy as np
import pytest

from facedetail.acquisition.warp import (
    MARKER_LINE_PAIRS,
    beier_neely_map,
    beier_neely_points,
    marker_line_indices,
    marker_lines,
    warp_image,
)
from facedetail.errors import InputError
from synthetic_capture.head import MARKER_IDS  # noqa: E402  (the one list of ids)


def _grid(h, w):
    gy, gx = np.mgrid[0:h, 0:w].astype(np.float64)
    return gx, gy


def _smooth_image(rng, h, w):
    return cv2.GaussianBlur(rng.uniform(0, 10, (h, w)).astype(np.float32), (0, 0), 3)


def test_identical_lines_give_the_identity_map_exactly():
    rng = np.random.default_rng(0)
    lines = rng.uniform(5, 90, size=(12, 2, 2))
    map_x, map_y = beier_neely_map(lines, lines, (64, 96))
    gx, gy = _grid(64, 96)
    np.testing.assert_array_equal(map_x, gx.astype(np.float32))
    np.testing.assert_array_equal(map_y, gy.astype(np.float32))


@pytest.mark.parametrize("theta, shift", [(0.0, (7.0, -4.0)), (0.3, (12.5, -7.25)), (-0.5, (3.0, 9.0))])
def test_a_rigid_motion_of_all_lines_gives_that_warp(theta, shift):
    rng = np.random.default_rng(1)
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    t = np.array(shift)
    src = rng.uniform(20, 100, size=(6, 2, 2))
    dst = src @ R.T + t  # the destination is the source moved by x -> R x + t
    map_x, map_y = beier_neely_map(src, dst, (128, 128))
    gx, gy = _grid(128, 128)
    inverse = (np.stack([gx, gy], -1) - t) @ np.linalg.inv(R).T
    assert np.abs(map_x - inverse[..., 0]).max() < 1e-4  # px (float32 storage)
    assert np.abs(map_y - inverse[..., 1]).max() < 1e-4
    img = _smooth_image(rng, 128, 128)
    ours, valid = warp_image(img, map_x, map_y)
    ref = cv2.warpAffine(img, np.hstack([R, t[:, None]]), (128, 128), flags=cv2.INTER_LINEAR)
    inner = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert inner.sum() > 5000
    assert np.abs(ours - ref)[inner].max() < 1e-4  # image values span ~0..10


def test_a_map_restricted_to_some_pixels_equals_the_full_map_there():
    rng = np.random.default_rng(5)
    src = rng.uniform(10, 90, size=(7, 2, 2))
    dst = src + rng.normal(0, 3, size=src.shape)
    where = rng.random((80, 100)) < 0.3
    full = beier_neely_map(src, dst, (80, 100))
    part = beier_neely_map(src, dst, (80, 100), where=where, chunk=997)
    for f, q in zip(full, part):
        np.testing.assert_array_equal(q[where], f[where])
        assert (q[~where] == -1).all()
    img = _smooth_image(rng, 80, 100)
    _, valid = warp_image(img, *part)
    assert not valid[~where].any()


def test_a_point_on_a_single_line_maps_to_the_corresponding_point():
    src = np.array([[[10.0, 20.0], [50.0, 35.0]]])
    dst = np.array([[[30.0, 30.0], [60.0, 90.0]]])
    u = np.linspace(0, 1, 11)
    on_dst = dst[0, 0] + u[:, None] * (dst[0, 1] - dst[0, 0])
    expected = src[0, 0] + u[:, None] * (src[0, 1] - src[0, 0])
    np.testing.assert_allclose(beier_neely_points(src, dst, on_dst), expected, atol=1e-12)


def test_points_on_lines_map_exactly_with_a_zero():
    rng = np.random.default_rng(2)
    # destination lines through pixel centres (integer endpoints, axis-aligned and diagonal)
    dst = np.array([[[10.0, 10.0], [40.0, 10.0]], [[60.0, 20.0], [60.0, 70.0]], [[15.0, 30.0], [45.0, 60.0]]])
    src = dst + rng.normal(scale=4.0, size=dst.shape)
    for k in range(3):
        P, Q = dst[k]
        n = int(np.abs(Q - P).max())
        u = np.arange(n + 1) / n
        on = P + u[:, None] * (Q - P)
        expected = src[k, 0] + u[:, None] * (src[k, 1] - src[k, 0])
        got = beier_neely_points(src, dst, on, a=0.0)
        np.testing.assert_allclose(got, expected, atol=1e-9)
        # with the paper's a = 1 the other lines pull it away a little (not exact)
        assert np.abs(beier_neely_points(src, dst, on, a=1.0) - expected).max() > 1e-3
    map_x, map_y = beier_neely_map(src, dst, (80, 80), a=0.0)
    assert map_x[10, 25] == pytest.approx(src[0, 0, 0] + 0.5 * (src[0, 1, 0] - src[0, 0, 0]), abs=1e-4)
    assert map_y[10, 25] == pytest.approx(src[0, 0, 1] + 0.5 * (src[0, 1, 1] - src[0, 0, 1]), abs=1e-4)
    assert np.isfinite(map_x).all() and np.isfinite(map_y).all()


def test_warp_image_translation_and_mask():
    rng = np.random.default_rng(3)
    img = rng.uniform(0, 1, (40, 50, 3)).astype(np.float32)
    gx, gy = _grid(40, 50)
    map_x, map_y = (gx + 3).astype(np.float32), (gy - 2).astype(np.float32)  # sample 3 right, 2 up
    warped, valid = warp_image(img, map_x, map_y)
    np.testing.assert_array_equal(warped[2:, :47], img[:38, 3:])
    assert valid[2:, :47].all() and not valid[:2].any() and not valid[:, 47:].any()
    assert (warped[~valid] == 0).all()
    mask = np.ones((40, 50), bool)
    mask[20, 20] = False  # one bad source pixel
    half = warp_image(img, (gx + 0.5).astype(np.float32), gy.astype(np.float32), mask)[1]
    assert not half[20, 19] and not half[20, 20] and half[20, 21] and half[21, 19]
    u8 = (img[..., 0] * 255).astype(np.uint8)
    w8, _ = warp_image(u8, map_x, map_y)
    assert w8.dtype == np.uint8 and w8.shape == (40, 50)
    np.testing.assert_array_equal(w8[2:, :47], u8[:38, 3:])


def test_marker_lines_and_the_default_pairs():
    ids = set(MARKER_IDS)
    used = {n for pair in MARKER_LINE_PAIRS for n in pair}
    assert used == ids  # every marker takes part in some line
    assert len(set(map(frozenset, MARKER_LINE_PAIRS))) == len(MARKER_LINE_PAIRS) >= 25
    idx = marker_line_indices(MARKER_IDS)
    assert idx.shape == (len(MARKER_LINE_PAIRS), 2)
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 100, (len(MARKER_IDS), 2))
    lines = marker_lines(pts, idx)
    k = MARKER_LINE_PAIRS.index(("mouth_corner_l", "lip_upper"))
    np.testing.assert_array_equal(lines[k], pts[[MARKER_IDS.index("mouth_corner_l"), MARKER_IDS.index("lip_upper")]])
    found = np.ones(len(MARKER_IDS), bool)
    found[MARKER_IDS.index("chin")] = False
    kept = marker_line_indices(MARKER_IDS, found=found)
    assert len(kept) == len(idx) - sum("chin" in pair for pair in MARKER_LINE_PAIRS)
    with pytest.raises(InputError, match="not among the marker ids"):
        marker_line_indices(MARKER_IDS[:-1])


def test_bad_lines_are_rejected():
    good = np.array([[[0.0, 0.0], [10.0, 0.0]], [[0.0, 5.0], [10.0, 5.0]]])
    zero = good.copy()
    zero[1, 1] = zero[1, 0]
    with pytest.raises(InputError, match=r"warp\.dst_lines: line 1 has zero length"):
        beier_neely_map(good, zero, (8, 8))
    with pytest.raises(InputError, match=r"warp\.dst_lines: expected 2 lines"):
        beier_neely_map(good, good[:1], (8, 8))
    with pytest.raises(InputError, match=r"warp\.src_lines"):
        beier_neely_map(good[:, :1], good, (8, 8))
    with pytest.raises(InputError, match=r"warp\.pairs"):
        marker_lines(np.zeros((3, 2)), np.array([[0, 3]]))
