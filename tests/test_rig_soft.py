"""The ``soft`` skin model: diffusion-softened shading normals, against the closed-form transfer
function of the resolvent (M + ℓ² L)⁻¹ M on a corrugated plane, and through the renderer."""

import numpy as np
import pytest

from facedetail.formats.mesh_io import vertex_normals
from facedetail.geometry.cameras import look_at
from synthetic_capture.rig.analytic import grid_plane
from synthetic_capture.rig.config import ReflectanceConfig
from synthetic_capture.rig.relight import projector
from synthetic_capture.rig.render import render_expression
from synthetic_capture.rig.scene import MeshScene, Surface
from synthetic_capture.rig.soft_normals import NormalSoftener, cotangent_laplacian

HALF, CELLS = 20.0, 160          # 0.25 mm grid
LAM, AMP, ELL = 8.0, 0.05, 1.0   # ripple wavelength and height (mm), scatter length (mm)
K = 2 * np.pi / LAM


@pytest.fixture(scope="module")
def ripple():
    m = grid_plane(HALF, CELLS)
    v = m.vertices.copy()
    v[:, 2] = AMP * np.sin(K * v[:, 0])
    return m, v, vertex_normals(v, m.faces)


def _amplitude(x, y):
    A = np.stack([np.sin(K * x), np.cos(K * x), np.ones_like(x), x, x * x], 1)
    c = np.linalg.lstsq(A, y, rcond=None)[0]
    return np.hypot(c[0], c[1])


def test_cotangent_laplacian_kills_linear_functions(ripple):
    m, v, _ = ripple
    lap, area = cotangent_laplacian(m.vertices, m.faces)
    f = 2.0 * m.vertices[:, 0] - 3.0 * m.vertices[:, 1] + 1.0
    interior = (np.abs(m.vertices[:, 0]) < HALF - 1) & (np.abs(m.vertices[:, 1]) < HALF - 1)
    assert np.abs(lap @ f)[interior].max() < 1e-9
    assert abs(area.sum() - (2 * HALF) ** 2) < 1e-9
    assert np.abs(lap - lap.T).max() < 1e-12


def test_blur_attenuates_a_ripple_like_the_resolvent(ripple):
    m, v, n = ripple
    soft = NormalSoftener(v, m.faces, ELL, weight=1.0)
    nb = soft.blur(n)
    inner = (np.abs(v[:, 0]) < 12) & (np.abs(v[:, 1]) < 12)  # 8 ℓ from the open edges
    x = v[inner, 0]
    got = _amplitude(x, nb[inner, 0]) / _amplitude(x, n[inner, 0])
    h = 2 * HALF / CELLS  # the grid's discrete Laplacian symbol (4/h²) sin²(kh/2) ≈ k²
    want = 1 / (1 + ELL ** 2 * 4 / h ** 2 * np.sin(K * h / 2) ** 2)
    assert abs(got / want - 1) < 0.005, f"attenuation {got:.4f}, expected {want:.4f}"
    assert abs(want - 1 / (1 + (ELL * K) ** 2)) < 0.002
    w = 0.3
    mixed = NormalSoftener(v, m.faces, ELL, weight=w).soften(n)
    ref = (1 - w) * n + w * nb
    assert np.abs(mixed - ref / np.linalg.norm(ref, axis=1, keepdims=True)).max() < 1e-9


def test_soft_model_renders_softer_shading_but_keeps_true_normals(ripple):
    m, v, n = ripple
    cam = look_at([0, 0, 300], [0, 0, 0], fov_x_deg=4.0, width=96, height=96)  # 21 mm across
    light = projector([300, 0, 300], [0, 0, 0], fov_deg=30, intensity=1e5)
    albedo = np.full((4, 4, 3), 0.5, np.float32)
    w = 0.8
    shading = NormalSoftener(v, m.faces, ELL, w).soften(n)
    flat = np.tile([0.0, 0.0, 1.0], (len(v), 1))
    sc = MeshScene({"c": cam}, m.faces, m.uv, v, n, albedo, light,
                   surface=Surface(ReflectanceConfig("soft")), spp=4)
    images = {}
    for name, geo, sh in (("flat", m.vertices, None), ("lambert", v, None), ("soft", v, shading)):
        normals = flat if name == "flat" else n
        (_, r), = render_expression(sc, geo, normals, sh, ["c"], {"c": 0},
                                    np.ones((4, 4), np.uint8))
        images[name] = r
    x = images["lambert"].truth["position"][..., 0].astype(np.float64).ravel()
    amp = {k: _amplitude(x, (images[k].radiance[..., 0] / images["flat"].radiance[..., 0]).ravel())
           for k in ("lambert", "soft")}
    want = (1 - w) + w / (1 + (ELL * K) ** 2)  # Lambert is linear in n for small slopes
    assert abs(amp["soft"] / amp["lambert"] / want - 1) < 0.03, (amp, want)
    # the truth keeps the geometric normals, not the softened ones
    t = images["soft"].truth
    assert np.array_equal(t["normal"], images["lambert"].truth["normal"])
