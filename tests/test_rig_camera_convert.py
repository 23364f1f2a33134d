"""The rig's camera conversion: OpenCV cameras <-> Mitsuba's perspective sensor (round trip,
Mitsuba's own sensor rays, refusal of non-square pixels)."""

import numpy as np
import pytest
from test_cameras import _cam

from facedetail.geometry.cameras import Camera
from synthetic_capture.rig.camera_convert import from_mitsuba, to_mitsuba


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
