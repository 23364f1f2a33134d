"""Camera helpers: against OpenCV, round trips, and Mitsuba's own sensor rays."""

import cv2
import numpy as np
import pytest

from facedetail.geometry.cameras import Camera, from_mitsuba, look_at, to_mitsuba


def _cam(dx=0.0, dy=0.0):
    cam = look_at([180.0, 60.0, 560.0], [0, 0, 0], fov_x_deg=22, width=96, height=80)
    K = cam.K.copy()
    K[0, 2] += dx
    K[1, 2] += dy
    return Camera(K, cam.R_w2c, cam.t_w2c_mm, cam.width, cam.height)


def _points(n=50, seed=1):
    return np.random.default_rng(seed).uniform(-80, 80, (n, 3))


def test_look_at_is_opencv_convention():
    cam = _cam()
    np.testing.assert_allclose(cam.R_w2c @ cam.R_w2c.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(cam.R_w2c) == pytest.approx(1.0)
    # the target projects to the image centre, the world up (+Y) to smaller pixel rows
    c = cam.project(np.array([[0.0, 0, 0], [0, 10, 0]]))
    np.testing.assert_allclose(c[0], [(96 - 1) / 2, (80 - 1) / 2], atol=1e-9)
    assert c[1, 1] < c[0, 1]


def test_project_matches_cv2_projectPoints():
    cam = _cam(3.2, -1.7)
    X = _points()
    rvec, _ = cv2.Rodrigues(cam.R_w2c)
    ref, _ = cv2.projectPoints(X, rvec, cam.t_w2c_mm, cam.K, None)
    np.testing.assert_allclose(cam.project(X), ref[:, 0], atol=1e-9)
    # and P = K [R|t] gives the same
    h = np.hstack([X, np.ones((len(X), 1))]) @ cam.P.T
    np.testing.assert_allclose(h[:, :2] / h[:, 2:], ref[:, 0], atol=1e-9)


def test_backproject_round_trip():
    cam = _cam(2.0, 1.0)
    X = _points()
    back = cam.backproject(cam.project(X), cam.depth(X))
    np.testing.assert_allclose(back, X, atol=1e-9)
    rays = cam.rays(cam.project(X))
    to_points = (X - cam.centre_mm) / np.linalg.norm(X - cam.centre_mm, axis=1, keepdims=True)
    np.testing.assert_allclose(rays, to_points, atol=1e-12)


def test_project_then_triangulate_round_trip():
    left = look_at([-200.0, 0, 560], [0, 0, 0], fov_x_deg=22, width=96, height=80)
    right = look_at([200.0, 0, 560], [0, 0, 0], fov_x_deg=22, width=96, height=80)
    X = _points()
    ref = cv2.triangulatePoints(left.P, right.P, left.project(X).T, right.project(X).T)
    np.testing.assert_allclose((ref[:3] / ref[3]).T, X, atol=1e-6)


def test_mitsuba_round_trip():
    cam = _cam(4.5, -2.25)
    back = from_mitsuba(to_mitsuba(cam))
    np.testing.assert_allclose(back.K, cam.K, atol=1e-9)
    np.testing.assert_allclose(back.R_w2c, cam.R_w2c, atol=1e-12)
    np.testing.assert_allclose(back.t_w2c_mm, cam.t_w2c_mm, atol=1e-9)


def test_mitsuba_sensor_rays_hit_the_projected_pixels():
    """Mitsuba's own perspective sensor, built from to_mitsuba, shoots its pixel-centre rays
    through the points that Camera.project puts at those pixels (principal point included)."""
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("llvm_ad_rgb")
    cam = _cam(5.3, -3.1)
    p = to_mitsuba(cam)
    sensor = mi.load_dict({
        "type": "perspective", "fov": p["fov"], "fov_axis": "x",
        "principal_point_offset_x": p["principal_point_offset_x"],
        "principal_point_offset_y": p["principal_point_offset_y"],
        "to_world": mi.ScalarTransform4f(p["to_world"].tolist()),
        "film": {"type": "hdrfilm", "width": cam.width, "height": cam.height}})
    pix = np.array([[0.0, 0.0], [10.0, 20.0], [95.0, 79.0], [47.5, 39.5]])
    film = (pix + 0.5) / [cam.width, cam.height]
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(film[:, 0], film[:, 1]), mi.Point2f(0.5, 0.5))
    X = np.array(ray.o).T + 500.0 * np.array(ray.d).T
    np.testing.assert_allclose(cam.project(X), pix, atol=1e-3)


def test_to_mitsuba_rejects_non_square_pixels():
    cam = _cam()
    K = cam.K.copy()
    K[1, 1] *= 1.1
    with pytest.raises(ValueError, match="fx == fy"):
        to_mitsuba(Camera(K, cam.R_w2c, cam.t_w2c_mm, cam.width, cam.height))
