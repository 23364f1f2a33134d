import cv2
import numpy as np
import pytest

from facedetail.acquisition.triangulation import (
    reprojection_residuals,
    triangulate,
    triangulate_linear,
)
from facedetail.errors import InputError
from facedetail.geometry.cameras import look_at


def _rig():
    kw = dict(fov_x_deg=30.0, width=640, height=480)
    return [look_at((-250.0, 20.0, 450.0), (0, 0, 80), **kw),
            look_at((0.0, 0.0, 500.0), (0, 0, 80), **kw),
            look_at((250.0, -20.0, 450.0), (0, 0, 80), **kw)]


def _points(rng, n=40):
    return rng.uniform([-70, -90, 40], [70, 90, 110], size=(n, 3))


def test_round_trip_exact_without_noise():
    rng = np.random.default_rng(0)
    cams = _rig()
    X = _points(rng)
    P = np.stack([c.P for c in cams])
    pix = np.stack([c.project(X) for c in cams])
    Xr = triangulate_linear(P, pix)
    assert np.abs(Xr - X).max() < 1e-8
    assert reprojection_residuals(P, pix, Xr).max() < 1e-8
    # Two views are enough.
    assert np.abs(triangulate_linear(P[:2], pix[:2]) - X).max() < 1e-8


def test_agrees_with_opencv_under_noise():
    rng = np.random.default_rng(1)
    cams = _rig()[::2]
    X = _points(rng)
    P = np.stack([c.P for c in cams])
    pix = np.stack([c.project(X) for c in cams]) + rng.normal(0, 0.5, (2, len(X), 2))
    ours = triangulate_linear(P, pix)
    h = cv2.triangulatePoints(P[0], P[1], pix[0].T.copy(), pix[1].T.copy())
    ref = (h[:3] / h[3]).T
    # The same DLT minimiser as OpenCV (P = K [R|t] already has a unit-norm third row).
    assert np.abs(ours - ref).max() < 1e-6, np.abs(ours - ref).max()
    assert np.abs(ours - X).max() < 3.0
    res = reprojection_residuals(P, pix, ours)
    assert res.shape == (2, len(X)) and np.median(res) < 1.0


def test_residuals_measure_a_known_offset():
    cams = _rig()
    X = np.array([[0.0, 0.0, 90.0]])
    P = np.stack([c.P for c in cams])
    pix = np.stack([c.project(X) for c in cams])
    pix[1, 0] += (3.0, 4.0)
    res = reprojection_residuals(P, pix, X)
    assert res[1, 0] == pytest.approx(5.0) and res[0, 0] == pytest.approx(0.0, abs=1e-9)


def test_identical_cameras_are_flagged_not_garbage():
    cam = _rig()[1]
    X = _points(np.random.default_rng(2), 5)
    P = np.stack([cam.P, cam.P])
    pix = np.stack([cam.project(X)] * 2)
    t = triangulate(P, pix)
    assert not t.valid.any() and np.isnan(t.points).all()
    assert "identical cameras" in t.reason[0]
    with pytest.raises(InputError, match="cannot be triangulated"):
        triangulate_linear(P, pix)


def test_point_on_the_baseline_is_flagged():
    kw = dict(fov_x_deg=40.0, width=200, height=200)
    c1 = look_at((0, 0, 600.0), (0, 0, 0), **kw)
    c2 = look_at((0, 0, 800.0), (0, 0, 0), **kw)     # behind c1 on the same axis
    X = np.array([[0.0, 0.0, 50.0], [30.0, 10.0, 50.0]])  # on the baseline, and off it
    P = np.stack([c1.P, c2.P])
    t = triangulate(P, np.stack([c1.project(X), c2.project(X)]))
    assert not t.valid[0], t.reason
    # Off the baseline the rays still meet at a small angle (about 1 degree): flagged too.
    assert t.parallax_deg[1] < 1.5
    t2 = triangulate(P, np.stack([c1.project(X), c2.project(X)]), min_parallax_deg=0.5)
    assert t2.valid[1] and np.abs(t2.points[1] - X[1]).max() < 1e-6


def test_unobserved_views_are_ignored():
    rng = np.random.default_rng(3)
    cams = _rig()
    X = _points(rng, 6)
    P = np.stack([c.P for c in cams])
    pix = np.stack([c.project(X) for c in cams])
    observed = np.ones((3, 6), bool)
    pix[0, 2] = np.nan          # a missing detection in one view
    observed[0, 2] = False
    observed[1:, 4] = False     # only one view left for point 4
    t = triangulate(P, pix, observed=observed)
    assert list(t.valid) == [True, True, True, True, False, True]
    assert np.abs(t.points[t.valid] - X[t.valid]).max() < 1e-8
    assert "needs 2" in t.reason[4]


def test_point_behind_the_cameras_is_flagged():
    cams = _rig()
    P = np.stack([c.P for c in cams[:2]])
    X = np.array([[0.0, 0.0, 1500.0]])   # behind both cameras (they sit at z ~ 450-500)
    pix = np.stack([c.project(X) for c in cams[:2]])
    t = triangulate(P, pix)
    assert not t.valid[0] and "behind" in t.reason[0]


@pytest.mark.parametrize("P_shape, pix_shape, match", [
    ((1, 3, 4), (1, 5, 2), "at least 2 views"),
    ((2, 3, 3), (2, 5, 2), r"\(V, 3, 4\)"),
    ((2, 3, 4), (3, 5, 2), "pixel coordinates"),
])
def test_bad_shapes(P_shape, pix_shape, match):
    with pytest.raises(InputError, match=match):
        triangulate_linear(np.ones(P_shape), np.ones(pix_shape))


def test_nan_pixel_marked_observed_is_an_error():
    cams = _rig()
    P = np.stack([c.P for c in cams])
    pix = np.zeros((3, 2, 2))
    pix[1, 1, 0] = np.nan
    with pytest.raises(InputError, match="point 1 in view 1"):
        triangulate_linear(P, pix)
