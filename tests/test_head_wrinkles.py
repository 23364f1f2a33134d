"""Wrinkles: where and when they form, how deep and wide, and that the mesh and the height map
carry the same displacement."""

from dataclasses import replace

import numpy as np
import pytest
from head_common import bilinear, tiny_head

from facedetail.formats.mesh_io import vertex_normals
from synthetic_capture.head import CONTROLS, anatomy, coords, wrinkles
from synthetic_capture.head.identity import sample_identity

FAMILY_CONTROLS = {
    "forehead": {"inner_brow_raiser": 1.0, "outer_brow_raiser": 1.0},
    "glabella": {"brow_lowerer": 1.0},
    "crows_feet": {"cheek_raiser": 1.0, "lip_corner_puller": 1.0},
    "nasolabial": {"lip_corner_puller": 1.0},
    "bunny": {"nose_wrinkler": 1.0},
    "lip_lines": {"lip_pucker": 1.0},
}
# a canonical line across each family's furrows: (x0, y0, x1, y1)
CROSSINGS = {
    "forehead": (8.0, 36.0, 8.0, 84.0), "glabella": (-15.0, 20.0, 15.0, 20.0),
    "crows_feet": (75.0, -12.0, 75.0, 24.0), "nasolabial": (15.0, -45.0, 50.0, -45.0),
    "bunny": (2.0, 6.0, 20.0, 6.0), "lip_lines": (-25.0, -50.5, 25.0, -50.5),
}


def _driven(control):
    return [f.name for f in wrinkles.FAMILIES if any(c == control for c, _ in f.drivers)]


def test_expected_families_and_drivers():
    assert set(wrinkles.FAMILY_NAMES) == set(FAMILY_CONTROLS)
    assert "forehead" in _driven("inner_brow_raiser") and "forehead" in _driven("outer_brow_raiser")
    assert _driven("brow_lowerer") == ["glabella"]
    assert set(_driven("cheek_raiser")) >= {"crows_feet"}
    assert set(_driven("lip_corner_puller")) == {"crows_feet", "nasolabial"}
    assert _driven("nose_wrinkler") == ["bunny"] and _driven("lip_pucker") == ["lip_lines"]


@pytest.mark.parametrize("control", CONTROLS)
def test_wrinkles_appear_only_in_their_regions_and_only_for_their_controls(control):
    h = tiny_head(0)
    g = h.geometry({control: 1.0})
    regions = h.wrinkle_regions_uv()
    driven = _driven(control)
    allowed = np.zeros_like(g.height_uv, bool)
    for name in driven:
        allowed |= regions[name]
    assert not np.any(g.height_uv[~allowed]), f"{control}: wrinkles outside {driven}"
    for name in driven:
        assert np.abs(g.height_uv[regions[name]]).max() > 0.02, f"{control}: no {name} wrinkles"
    # the mesh too: displaced vertices lie in the driven families' regions
    qx, qy = anatomy.rest_map(coords.u_to_x(h.uv[:, 0]), coords.v_to_y(h.uv[:, 1]))
    inside = np.zeros(len(h.uv), bool)
    for f in wrinkles.FAMILIES:
        if f.name in driven:
            inside |= wrinkles.in_region(f, qx, qy)
    assert not np.any(g.height[~inside])
    if not driven:
        assert np.array_equal(g.detailed, g.smooth)


def test_depth_grows_nonlinearly_from_an_onset_and_saturates():
    h = tiny_head(1)
    lines = {L.family.name: L for L in h.wrinkle_lines}
    onset = lines["glabella"].onset
    acts = np.array([0.0, onset - 0.02, onset + 0.05, 0.5, 0.7, 0.9, 0.95, 1.0])
    depth = np.array([-h.geometry({"brow_lowerer": a}).height_uv.min() for a in acts])
    assert depth[0] == 0.0 and depth[1] == 0.0                      # nothing below the onset
    assert np.all(np.diff(depth[1:-1]) > 0) and depth[-1] >= depth[-2]   # then it deepens
    assert depth[2] < 0.1 * depth[-1]                              # slowly at first
    assert depth[-2] > 0.99 * depth[-1]                             # and saturates near full
    mid = (depth[4] - depth[3]) / 0.2                               # steepest in the middle
    assert mid > (depth[2] - depth[1]) / 0.07 and mid > (depth[-1] - depth[-2]) / 0.05


def _profile(ident, family, n=4000):
    """Height (mm) and 3D arc length (mm) along the family's crossing line on the neutral head."""
    x0, y0, x1, y1 = CROSSINGS[family]
    t = np.linspace(0.0, 1.0, n)
    x, y = x0 + (x1 - x0) * t, y0 + (y1 - y0) * t
    qx, qy = anatomy.rest_map(x, y)
    hgt = wrinkles.height(wrinkles.identity_lines(ident), FAMILY_CONTROLS[family], qx, qy,
                          families=(family,))
    P = anatomy.neutral_positions(x, y, ident) * anatomy.world_scale(ident)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    return s, hgt


def _deepest_furrow(s, hgt):
    """(depth, FWHM) of the deepest groove of a profile, in mm."""
    k = int(np.argmin(hgt))
    depth = -hgt[k]
    half = hgt > -0.5 * depth
    left = k - np.argmax(half[k::-1])
    right = k + np.argmax(half[k:])
    return depth, s[right] - s[left]


@pytest.mark.parametrize("family", sorted(FAMILY_CONTROLS))
def test_furrows_have_real_sizes_and_deepen_with_age(family):
    ident = sample_identity(4)
    sizes = {}
    for age in (0.2, 0.9):
        s, hgt = _profile(replace(ident, age=age), family)
        sizes[age] = _deepest_furrow(s, hgt)
        depth, width = sizes[age]
        assert 0.05 <= depth <= 1.0, f"{family} age {age}: depth {depth:.3f} mm"
        assert 0.5 <= width <= 3.0, f"{family} age {age}: width {width:.2f} mm"
    assert sizes[0.9][0] > 1.5 * sizes[0.2][0]            # older skin furrows deeper
    assert sizes[0.9][1] > sizes[0.2][1]                  # and wider
    young, old = (wrinkles.identity_lines(replace(ident, age=a)) for a in (0.2, 0.9))
    assert all(o.onset < y.onset for o, y in zip(old, young))   # and from a lower activation


def test_a_one_mm_furrow_spans_several_default_vertices():
    from synthetic_capture.head.layout import RESOLUTIONS
    assert RESOLUTIONS["default"].edge_face <= 0.5    # measured on the mesh in test_head_density


def test_detailed_minus_smooth_is_the_height_along_the_smooth_normal():
    h = tiny_head(0)
    ctr = {"inner_brow_raiser": 1.0, "brow_lowerer": 0.6, "lip_corner_puller": 0.9, "lip_pucker": 0.7}
    g = h.geometry(ctr)
    d = g.detailed - g.smooth
    assert np.allclose(d, g.height[:, None] * g.normals_smooth, atol=1e-12)
    # the normals are the smooth mesh's own (an independent implementation agrees off the seam)
    seam = (h.uv[:, 0] == 0) | (h.uv[:, 0] == 1) | (h.uv[:, 1] == 1)
    ref = vertex_normals(g.smooth, h.faces)
    assert np.abs(ref[~seam] - g.normals_smooth[~seam]).max() < 1e-9
    # the height is the analytic function at the vertices' UVs
    assert np.allclose(g.height, h.wrinkle_height_at(ctr, h.uv), atol=1e-12)


def test_height_map_is_the_same_function_sampled_at_the_texels():
    h = tiny_head(0)
    ctr = {"inner_brow_raiser": 1.0, "outer_brow_raiser": 0.8, "nose_wrinkler": 1.0}
    g = h.geometry(ctr)
    T = h.texture_size
    u, v = coords.texel_centres(T)
    U, V = np.meshgrid(u, v)
    ref = h.wrinkle_height_at(ctr, np.stack([U.ravel(), V.ravel()], 1)).reshape(T, T)
    assert np.allclose(g.height_uv, ref, atol=1e-6)
    assert g.height_uv.dtype == np.float32 and g.height_uv.shape == (T, T)


def test_height_map_read_at_the_vertices_matches_their_displacement():
    # bilinear reading of the texel grid differs from the vertex values only by interpolation
    # error, bounded by (du^2 + dv^2) / 8 * max|h''|, h'' = 3 D / sigma^2 at a Ricker furrow's floor
    h = tiny_head(0)
    ctr = {"inner_brow_raiser": 1.0, "outer_brow_raiser": 1.0}
    g = h.geometry(ctr)
    L = next(L for L in h.wrinkle_lines if L.family.name == "forehead")
    T = h.texture_size
    sel = (np.abs(coords.u_to_x(h.uv[:, 0])) < 40) & (coords.v_to_y(h.uv[:, 1]) > 40) & \
          (coords.v_to_y(h.uv[:, 1]) < 80)
    du = np.max(np.abs(np.diff(coords.u_to_x(np.array([0.5 - 0.5 / T, 0.5 + 0.5 / T])))))
    dv = np.max(np.abs(np.diff(coords.v_to_y(np.array([0.7, 0.7 + 1.0 / T])))))
    bound = (du ** 2 + dv ** 2) / 8.0 * 3.0 * L.depth / L.sigma ** 2
    err = np.abs(bilinear(g.height_uv, h.uv[sel]) - g.height[sel])
    assert np.abs(g.height[sel]).max() > 0.2
    assert err.max() <= 1.05 * bound + 1e-6, (err.max(), bound)
