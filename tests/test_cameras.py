"""Camera helpers: against OpenCV, and round trips (Mitsuba's frame: test_rig_camera_convert)."""

import cv2
import numpy as np
import pytest

from facedetail.geometry.cameras import Camera, look_at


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
