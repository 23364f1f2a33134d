"""The relighting renderer, the UV rasteriser and the tangent-space normal-map encoding.

- UV raster (facedetail.geometry.surface_maps.uv_texel_grid): texel coverage against
  scikit-image's polygon rasteriser; barycentrics that reproduce the texel centres;
- tangent space (facedetail.geometry.tangent_space, as validation encodes a map for the
  Relighter): a map of the mesh's own normals encodes as flat (0.5, 0.5, 1);
- a flat normal map re-renders exactly like no normal map;
- the smooth mesh with a normal map baked from the detailed mesh renders like the detailed mesh
  (and far closer than the smooth mesh alone);
- a moved light (mi.traverse) renders like a renderer built with that light;
- the specular (principled) model puts its highlight at the mirror point of a sphere.
"""

import numpy as np
import pytest
from skimage.draw import polygon

from facedetail.formats.mesh_io import TriMesh, vertex_normals
from facedetail.geometry.cameras import look_at
from facedetail.geometry.surface_maps import uv_attribute, uv_texel_grid
from facedetail.geometry.tangent_space import encode_tangent_normals, world_to_tangent_normal_map
from synthetic_capture.rig.analytic import SphereHead, sphere_point, uv_sphere
from synthetic_capture.rig.config import ReflectanceConfig
from synthetic_capture.rig.relight import Relighter, projector

FLAT = np.array([0.5, 0.5, 1.0], np.float32)  # the encoded flat normal (0, 0, 1)


def _world_to_tangent(world_normals, mask, vertices, faces, uv, normals):
    """A world-space UV normal map -> the Relighter's normal-map texels (as validation encodes
    them): (encoded (T, T, 3) float32, flat where invalid; valid (T, T) bool)."""
    mesh = TriMesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int64),
                   np.asarray(uv, np.float64))
    local, valid = world_to_tangent_normal_map(world_normals, mesh, mask, vertex_normals=normals,
                                               return_mask=True)
    return encode_tangent_normals(local, np.float32), valid


def _psnr(a, b):
    return 10 * np.log10(max(a.max(), b.max()) ** 2 / np.mean((a - b) ** 2))


def test_uv_texel_grid_matches_scikit_image_and_reproduces_texel_centres():
    rng = np.random.default_rng(4)
    T = 64
    uv = rng.uniform(0.05, 0.95, (3, 2))
    face_id, bary = uv_texel_grid(uv, np.array([[0, 1, 2]]), T)
    rr, cc = polygon(uv[:, 1] * T - 0.5, uv[:, 0] * T - 0.5, shape=(T, T))
    ref = np.zeros((T, T), bool)
    ref[rr, cc] = True
    got = face_id >= 0
    assert abs(int(got.sum()) - int(ref.sum())) <= 0.05 * ref.sum()  # edge conventions differ
    assert (got & ref).sum() >= 0.95 * ref.sum()
    # a square of two triangles covers every texel, and uv interpolates to the texel centres
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    face_id, bary = uv_texel_grid(sq, faces, T)
    assert (face_id >= 0).all()
    centres = (np.arange(T) + 0.5) / T
    uu, vv = np.meshgrid(centres, centres)
    got_uv, _ = uv_attribute(sq, faces, (face_id, bary))
    assert np.abs(got_uv - np.stack([uu, vv], -1)).max() < 1e-12


@pytest.fixture(scope="module")
def wrinkled():
    head = SphereHead(0, "tiny", segments=(384, 192), texture_size=1024)
    geom = head.geometry({"inner_brow_raiser": 1.0})
    forehead = sphere_point(0.5, 0.5 + 40 / 180, head.radius)
    cam = look_at(forehead * 7, forehead, fov_x_deg=10, width=112, height=112)
    light = projector(forehead * 7 + np.array([150, 250, 0]), forehead, fov_deg=40,
                      intensity=1e6)
    albedo = head.albedo(disable=("marker", "brow", "regional"))
    return head, geom, cam, light, albedo


def test_tangent_encoding_of_the_mesh_own_normals_is_flat(wrinkled):
    head, geom, *_ = wrinkled
    ns = vertex_normals(geom.smooth, head.faces)
    enc, valid = _world_to_tangent(geom.normals_smooth_uv, geom.uv_mask, geom.smooth, head.faces,
                                   head.uv, ns)
    assert valid.mean() > 0.95
    assert np.abs(enc[valid] - FLAT).max() < 1e-5
    assert np.all(enc[~valid] == FLAT)


def test_flat_map_equals_no_map_and_baked_map_equals_detail(wrinkled):
    head, geom, cam, light, albedo = wrinkled
    ns = vertex_normals(geom.smooth, head.faces)
    nd = vertex_normals(geom.detailed, head.faces)
    detailed, _ = Relighter(cam, geom.detailed, head.faces, head.uv, albedo, light, normals=nd,
                            spp=4).render(seed=2)
    plain_r = Relighter(cam, geom.smooth, head.faces, head.uv, albedo, light, normals=ns, spp=4)
    plain, _ = plain_r.render(seed=2)
    mapped_r = Relighter(cam, geom.smooth, head.faces, head.uv, albedo, light, normals=ns,
                         spp=4, normal_map=True)  # flat until a map is set
    flat, _ = mapped_r.render(seed=2)
    assert np.abs(flat - plain).max() <= 1e-6 * plain.max()
    enc, _ = _world_to_tangent(geom.normals_detailed_uv, geom.uv_mask, geom.smooth, head.faces,
                               head.uv, ns)
    mapped_r.set_normal_map(enc)
    baked, _ = mapped_r.render(seed=2)
    p_baked, p_plain = _psnr(baked, detailed), _psnr(plain, detailed)
    assert p_baked > 50 and p_baked > p_plain + 15, (p_baked, p_plain)
    # the mesh can be swapped in place: the detailed mesh in the plain renderer
    plain_r.set_mesh(geom.detailed, nd)
    again, _ = plain_r.render(seed=2)
    assert np.array_equal(again, detailed)


def test_moved_light_renders_like_a_fresh_renderer(wrinkled):
    head, geom, cam, light, albedo = wrinkled
    moved = projector(np.asarray(light.position_mm) + [-200, -50, 30], light.target_mm,
                      fov_deg=light.fov_deg, intensity=2e6)
    r = Relighter(cam, geom.detailed, head.faces, head.uv, albedo, light, spp=4)
    before, _ = r.render(seed=1)
    r.set_light(moved.position_mm, moved.target_mm, intensity=moved.intensity)
    after, _ = r.render(seed=1)
    fresh, _ = Relighter(cam, geom.detailed, head.faces, head.uv, albedo, moved,
                         spp=4).render(seed=1)
    assert np.abs(after - fresh).max() <= 1e-6 * fresh.max()
    assert np.abs(after - before).max() > 0.1 * before.max()
    r.set_albedo(albedo * 0.5)  # a new texture (linear: half the radiance)
    half, _ = r.render(seed=1)
    assert np.abs(half - 0.5 * after).max() <= 1e-5 * after.max()


def test_specular_highlight_sits_at_the_mirror_point():
    m = uv_sphere(90.0, 192, 96)
    cam = look_at([0, 0, 600], [0, 0, 0], fov_x_deg=25, width=112, height=112)
    lpos = np.array([250.0, 250.0, 500.0])
    light = projector(lpos, [0, 0, 0], fov_deg=50, intensity=1e6)
    albedo = np.full((4, 4, 3), 0.3, np.float32)
    n = m.vertices / 90.0
    spec = Relighter(cam, m.vertices, m.faces, m.uv, albedo, light, normals=n, spp=4,
                     reflectance=ReflectanceConfig("specular", roughness=0.15))
    lamb = Relighter(cam, m.vertices, m.faces, m.uv, albedo, light, normals=n, spp=4)
    s_img, _ = spec.render()
    l_img, _ = lamb.render()
    diff = s_img[..., 0] - l_img[..., 0]
    y, x = np.unravel_index(np.argmax(diff), diff.shape)
    # mirror point: the sphere normal is the half vector of the directions to light and camera
    best, best_d = None, np.inf
    for p in m.vertices[m.vertices[:, 2] > 0]:
        nrm = p / 90.0
        wl = (lpos - p) / np.linalg.norm(lpos - p)
        wc = (cam.centre_mm - p) / np.linalg.norm(cam.centre_mm - p)
        h = (wl + wc) / np.linalg.norm(wl + wc)
        d = 1 - nrm @ h
        if d < best_d:
            best, best_d = p, d
    px = cam.project(best[None])[0]
    assert np.hypot(px[0] - x, px[1] - y) < 2.0, (px, (x, y))
    assert diff.max() > 0.2 * l_img.max()
