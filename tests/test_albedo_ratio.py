"""The neutral's fine albedo divided out of an image: on a plane under a point light, a freckled
albedo times the shading comes back as the shading times the albedo's broad part."""

import cv2
import numpy as np

from facedetail.acquisition.albedo_ratio import divide_fine_albedo, fine_albedo
from facedetail.formats.capture_format import Light
from facedetail.geometry.cameras import look_at
from facedetail.geometry.surface_maps import view_maps
from synthetic_capture.rig.analytic import grid_plane


def test_dividing_the_fine_albedo_removes_the_freckles_and_keeps_the_shading():
    plane = grid_plane(60.0, 40)                     # z = 0, facing +z, uv over [0, 1]²
    cam = look_at((0, 0, 400.0), (0, 0, 0), fov_x_deg=20.0, width=256, height=256)
    light = Light("point", np.array([80.0, 60.0, 300.0]), np.array([0, 0, -1.0]), 30.0, 1.0)
    view = view_maps(plane.vertices, plane.faces, plane.uv, cam)
    rng = np.random.default_rng(1)
    T = 1024
    spots = np.zeros((T, T), np.float32)
    # freckles of 2.3 mm (4 pixels of this camera, 0.55 mm a pixel; smaller ones the image
    # cannot resolve, and no ratio can cancel what the image does not show)
    for y, x in zip(rng.integers(0, T, 150), rng.integers(0, T, 150)):
        cv2.circle(spots, (int(x), int(y)), 10, 0.4, -1)
    spots = cv2.GaussianBlur(spots, (0, 0), 2.0)
    albedo_uv = (0.6 * (1 - spots))[..., None] * np.ones(3, np.float32)
    mx = (view.uv[..., 0] * T - 0.5).astype(np.float32)
    my = (view.uv[..., 1] * T - 0.5).astype(np.float32)
    albedo = cv2.remap(albedo_uv, mx, my, cv2.INTER_LINEAR)
    L = light.direction_to_light(view.position.reshape(-1, 3)).reshape(view.position.shape)
    shading = np.clip(np.einsum("ijc,ijc->ij", view.normal, L), 0, None)[..., None]
    image = np.where(view.mask[..., None], albedo * shading, 0).astype(np.float32)

    fine, known = fine_albedo(image, view, cam, plane.vertices, plane.faces, plane.uv, light)
    out = divide_fine_albedo(image, view, fine, known)

    inner = view.mask.copy()
    inner[:24], inner[-24:], inner[:, :24], inner[:, -24:] = False, False, False, False
    before = np.abs(image / np.maximum(shading, 1e-6) - 0.6 * (1 - spots.mean()))[inner].std()
    after_ratio = (out / np.maximum(shading, 1e-6))[inner]
    # the freckles are gone: what is left of the albedo is nearly uniform
    assert after_ratio.std() < 0.2 * before
    # and the shading is kept: the output is the shading times one broad albedo
    scale = np.median(after_ratio)
    assert np.abs(out[inner] - scale * shading[inner]).max() < 0.1 * scale
