"""Radiometry of the rig against closed form: a Lambertian plane under the projector.

Expected radiance L = ρ/π · E with E = I0 · p · cos θ_s / (d² cos³ θ_e) (the projector law of
docs/design.md §7, written in synthetic_capture.rig.projector.irradiance), and ρ · L_a for the
uniform ambient environment over an open plane.
"""

import numpy as np
import pytest

from facedetail.formats.mesh_io import vertex_normals
from facedetail.geometry.cameras import look_at
from synthetic_capture.rig.analytic import grid_plane, uv_sphere
from synthetic_capture.rig.projector import irradiance
from synthetic_capture.rig.relight import projector
from synthetic_capture.rig.scene import MeshScene

RHO = 0.5
N = 96


@pytest.fixture(scope="module")
def plane():
    m = grid_plane(150.0, 4)
    normals = np.tile([0.0, 0.0, 1.0], (len(m.vertices), 1))
    cam = look_at([0, 0, 500], [0, 0, 0], fov_x_deg=30, width=N, height=N)
    return m, normals, cam


def _expected(light, positions, pattern_value=1.0):
    X = positions.reshape(-1, 3).astype(np.float64)
    E = irradiance(X, np.tile([0, 0, 1.0], (len(X), 1)), light.position_mm, light.direction,
                   light.intensity)
    return (RHO / np.pi * E * pattern_value).reshape(positions.shape[:2])


def test_lambertian_plane_matches_projector_law(plane):
    m, normals, cam = plane
    # Off-axis: the plane is seen up to ~25° off the projector's axis, so cos³ matters.
    light = projector([150, 100, 400], [20, -10, 0], fov_deg=70, intensity=1.0e5)
    sc = MeshScene({"c": cam}, m.faces, m.uv, m.vertices, normals,
                   np.full((4, 4, 3), RHO, np.float32), light, spp=4)
    rgb, coverage = sc.render_rgb("c", seed=1)
    pos = sc.render_aov("c")["position"]
    want = _expected(light, pos)
    assert coverage.min() == 1.0
    rel = rgb / want[..., None] - 1.0
    assert np.abs(rel).max() < 0.005, f"max relative error {np.abs(rel).max():.4%}"
    # The test can tell the laws apart: without the 1/cos³ the corners are off by far more.
    wl = light.position_mm - pos.reshape(-1, 3)
    cos_e = ((-wl / np.linalg.norm(wl, axis=1, keepdims=True)) @ light.direction).reshape(N, N)
    no_cos3 = want * cos_e ** 3
    assert np.abs(rgb[..., 0] / no_cos3 - 1).max() > 0.08


def test_moved_light_matches_closed_form(plane):
    m, normals, cam = plane
    light = projector([0, 0, 700], [0, 0, 0], fov_deg=60, intensity=2.0e5)
    sc = MeshScene({"c": cam}, m.faces, m.uv, m.vertices, normals,
                   np.full((4, 4, 3), RHO, np.float32), light, spp=2)
    sc.set_light([-120, 60, 450], [10, 10, 0], intensity=3.0e5)
    rgb, _ = sc.render_rgb("c", seed=0)
    want = _expected(sc.light, sc.render_aov("c")["position"])
    assert np.abs(rgb[..., 1] / want - 1).max() < 0.005


def test_pattern_orientation_and_value(plane):
    """A quadrant pattern: row 0 projects up, column 0 to the projector's left (seen from behind
    it), and the irradiance scales with the pattern's linear value."""
    m, normals, cam = plane
    light = projector([150, 100, 400], [20, -10, 0], fov_deg=70, intensity=1.0e5)
    pat = np.ones((64, 64, 3), np.float32)
    pat[:, 32:] *= 0.25   # right half of the image
    pat[32:, :] *= 0.5    # bottom half of the image
    sc = MeshScene({"c": cam}, m.faces, m.uv, m.vertices, normals,
                   np.full((4, 4, 3), RHO, np.float32), light, spp=4, pattern=pat)
    rgb, _ = sc.render_rgb("c", seed=1)
    pos = sc.render_aov("c")["position"].reshape(-1, 3).astype(np.float64)
    ratio = (rgb[..., 0] / _expected(light, sc.render_aov("c")["position"])).ravel()
    z = light.direction
    left = np.cross(light.up, z)
    left /= np.linalg.norm(left)
    up = np.cross(z, left)
    rel = pos - light.position_mm
    px, py = rel @ left / (rel @ z), rel @ up / (rel @ z)
    for sel, value in [((px > 0.03) & (py > 0.03), 1.0), ((px < -0.03) & (py > 0.03), 0.25),
                       ((px > 0.03) & (py < -0.03), 0.5), ((px < -0.03) & (py < -0.03), 0.125)]:
        assert sel.sum() > 100
        assert np.abs(np.median(ratio[sel]) / value - 1) < 0.005


def test_ambient_term_on_open_plane(plane):
    """Uniform environment of radiance L_a over an open Lambertian plane: L = ρ · L_a."""
    m, normals, cam = plane
    big = grid_plane(5000.0, 2)  # wide enough to fill the view, open to the whole hemisphere
    light = projector([0, 0, 700], [0, 0, 0], fov_deg=10, intensity=1e-12)
    sc = MeshScene({"c": cam}, big.faces, big.uv, big.vertices,
                   np.tile([0.0, 0.0, 1.0], (len(big.vertices), 1)),
                   np.full((4, 4, 3), RHO, np.float32), light, ambient=0.04, spp=16)
    rgb, _ = sc.render_rgb("c", seed=3)
    mean = rgb.mean()
    assert abs(mean / (RHO * 0.04) - 1) < 0.005, f"mean {mean:.6f} vs {RHO * 0.04:.6f}"


def test_one_pass_lights_match_the_projector_law_each(plane):
    """render_lights (multilight.py): three projectors at three poses, one pass; each image is
    the closed form of its own light; Mitsuba's ``direct`` (render_rgb) sees their sum."""
    m, normals, cam = plane
    poses = [([150, 100, 400], [20, -10, 0], 1.0e5), ([-200, 50, 450], [0, 0, 0], 2.0e5),
             ([0, -180, 380], [-15, 20, 0], 1.5e5)]
    sc = MeshScene({"c": cam}, m.faces, m.uv, m.vertices, normals,
                   np.full((4, 4, 3), RHO, np.float32), projector(*poses[0][:2], fov_deg=70),
                   spp=4, lights=3)
    for k, (pos, target, intensity) in enumerate(poses):
        sc.set_light(pos, target, intensity=intensity, index=k)
    images, coverage = sc.render_lights("c", seed=1)
    where = sc.render_aov("c")["position"]
    assert len(images) == 3 and coverage.min() == 1.0
    for img, light in zip(images, sc.lights):
        rel = img / _expected(light, where)[..., None] - 1.0
        assert np.abs(rel).max() < 0.005, f"max relative error {np.abs(rel).max():.4%}"
    rgb, _ = sc.render_rgb("c", seed=1)     # one light picked per sample: noisy, same mean
    assert abs(rgb.mean() / sum(images).mean() - 1) < 0.02
    # the lights are told apart: light 1's image is not light 0's
    assert np.abs(images[1] / images[0] - 1).max() > 0.2


def test_one_pass_ambient_on_open_plane_and_shadows_match_direct():
    """The ambient estimate of render_lights: ρ · L_a on an open plane (every light's image);
    and on a sphere beside a plane (shadows cast by each light, ambient occluded near the
    contact) its images agree with Mitsuba's ``direct`` integrator, light by light."""
    big = grid_plane(5000.0, 2)
    cam = look_at([0, 0, 500], [0, 0, 0], fov_x_deg=30, width=N, height=N)
    faint = projector([0, 0, 700], [0, 0, 0], fov_deg=10, intensity=1e-12)
    sc = MeshScene({"c": cam}, big.faces, big.uv, big.vertices,
                   np.tile([0.0, 0.0, 1.0], (len(big.vertices), 1)),
                   np.full((4, 4, 3), RHO, np.float32), faint, ambient=0.04, spp=16, lights=2)
    for img in sc.render_lights("c", seed=3)[0]:
        assert abs(img.mean() / (RHO * 0.04) - 1) < 0.005

    ball, floor = uv_sphere(40.0, 96, 48), grid_plane(150.0, 8, z_mm=-40.0)
    V = np.vstack([ball.vertices, floor.vertices])
    F = np.vstack([ball.faces, floor.faces + len(ball.vertices)])
    UV = np.vstack([ball.uv, floor.uv])
    n = vertex_normals(V, F)
    view = look_at([0, -300, 350], [0, 0, 0], fov_x_deg=40, width=N, height=N)
    poses = [([250, 0, 250], [0, 0, 0]), ([-150, 200, 300], [0, 0, 0])]
    albedo = np.full((4, 4, 3), RHO, np.float32)
    one = MeshScene({"c": view}, F, UV, V, n, albedo, projector(*poses[0], fov_deg=80),
                    ambient=0.05, spp=64, lights=2)
    one.set_light(*poses[1], index=1)
    images, cov = one.render_lights("c", seed=5)
    for k, pose in enumerate(poses):
        ref_sc = MeshScene({"c": view}, F, UV, V, n, albedo, projector(*pose, fov_deg=80),
                           ambient=0.05, spp=256)
        ref, ref_cov = ref_sc.render_rgb("c", seed=7)
        full = (cov > 0.999) & (ref_cov > 0.999)
        lit = ref[..., 0] > 2 * 0.05 * RHO
        dark = full & ~lit              # shadowed: ambient only, occluded near the contact
        assert dark.sum() > 200 and (full & lit).sum() > 200
        # the shadows fall where direct's do, and the means agree within the noise
        assert np.mean(images[k][..., 0][dark] > 2 * 0.05 * RHO) < 0.02
        for sel in (full & lit, dark):
            got, want = images[k][..., 0][sel].mean(), ref[..., 0][sel].mean()
            assert abs(got / want - 1) < 0.01, f"light {k}: mean {got:.5f} vs direct {want:.5f}"
