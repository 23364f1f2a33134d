"""OpenCV cameras (facedetail.geometry.cameras) <-> the parameters of Mitsuba's ``perspective``
sensor; the rig's one conversion to Mitsuba's camera frame (no Mitsuba import).

Mitsuba's camera frame is x left, y up, z forward; OpenCV's is x right, y down, z forward.
Mitsuba's continuous film coordinate ``f`` has pixel (0, 0) covering [0, 1)², so the OpenCV
pixel coordinate of ``f`` (the centre of the top-left pixel at (0, 0)) is ``f - 0.5``.
"""

from __future__ import annotations

import numpy as np

from facedetail.geometry.cameras import Camera

_CV_FROM_MITSUBA = np.diag([-1.0, -1.0, 1.0])


def to_mitsuba(cam: Camera) -> dict:
    """Parameters of Mitsuba's ``perspective`` sensor that reproduce ``cam`` exactly.

    Returns dict with ``to_world`` (4, 4) float64, ``fov`` (degrees, along x),
    ``principal_point_offset_x`` / ``_y`` (fractions of the film size), ``width``, ``height``.
    Mitsuba has one focal length, so K must have square pixels and no skew.
    """
    K = cam.K
    if abs(K[0, 0] - K[1, 1]) > 1e-9 * K[0, 0] or abs(K[0, 1]) > 1e-12:
        raise ValueError("to_mitsuba: Mitsuba's perspective sensor needs fx == fy and no skew")
    W, H = cam.width, cam.height
    R_c2w = cam.R_w2c.T @ _CV_FROM_MITSUBA
    to_world = np.eye(4)
    to_world[:3, :3] = R_c2w
    to_world[:3, 3] = cam.centre_mm
    fov = np.degrees(2 * np.arctan(0.5 * W / K[0, 0]))
    return {
        "to_world": to_world,
        "fov": float(fov),
        # Mitsuba shifts the image the other way from K's principal point (measured in a test).
        "principal_point_offset_x": float((0.5 * W - 0.5 - K[0, 2]) / W),
        "principal_point_offset_y": float((0.5 * H - 0.5 - K[1, 2]) / H),
        "width": int(W),
        "height": int(H),
    }


def from_mitsuba(params: dict) -> Camera:
    """Inverse of :func:`to_mitsuba`."""
    W, H = int(params["width"]), int(params["height"])
    T = np.asarray(params["to_world"], np.float64)
    R_c2w = T[:3, :3] @ _CV_FROM_MITSUBA
    scale = np.linalg.norm(R_c2w, axis=0)
    R_w2c = (R_c2w / scale).T
    f = 0.5 * W / np.tan(0.5 * np.radians(params["fov"]))
    cx = 0.5 * W - 0.5 - params["principal_point_offset_x"] * W
    cy = 0.5 * H - 0.5 - params["principal_point_offset_y"] * H
    K = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
    return Camera(K, R_w2c, -R_w2c @ T[:3, 3], W, H)
