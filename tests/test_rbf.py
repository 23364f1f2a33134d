"""Thesis 4.3 RBF deformation: interpolation, affine reproduction, degenerate centres."""

import numpy as np
import pytest
from scipy.interpolate import RBFInterpolator

from facedetail.errors import InputError
from facedetail.synthesis.rbf import MeshDeformer, RBFDeformer, deform_mesh


def _face_like_centres(rng, n=26):
    """Points scattered over a face-sized patch of a sphere (mm), like the 26 markers."""
    theta = rng.uniform(-1.0, 1.0, n)
    phi = rng.uniform(-0.9, 0.9, n)
    r = 95.0
    return np.column_stack([r * np.sin(theta) * np.cos(phi), r * np.sin(phi), r * np.cos(theta) * np.cos(phi)])


@pytest.mark.parametrize("phi", ["exp64", "gauss16", "r"])
def test_interpolates_the_values_at_the_centres(phi):
    rng = np.random.default_rng(0)
    centres = _face_like_centres(rng)
    values = rng.normal(scale=5.0, size=centres.shape)
    S = RBFDeformer(centres, values, phi=phi)
    assert np.abs(S(centres) - values).max() <= 1e-9  # mm


@pytest.mark.parametrize("phi", ["exp64", "gauss16", "r"])
def test_reproduces_an_affine_field_exactly(phi):
    rng = np.random.default_rng(1)
    centres = _face_like_centres(rng)
    M = rng.normal(scale=0.1, size=(3, 3))
    t = rng.normal(scale=3.0, size=3)
    S = RBFDeformer(centres, centres @ M.T + t, phi=phi)
    points = rng.uniform(-120, 120, size=(1000, 3))
    assert np.abs(S(points) - (points @ M.T + t)).max() <= 1e-9
    assert np.abs(S.coeffs).max() <= 1e-9  # all of it in the affine part


def test_biharmonic_variant_matches_scipy():
    # phi(r) = r with a linear polynomial is SciPy's kernel="linear" (-r), degree=1: same interpolant
    rng = np.random.default_rng(2)
    centres = _face_like_centres(rng)
    values = rng.normal(scale=5.0, size=centres.shape)
    points = rng.uniform(-100, 100, size=(500, 3))
    ours = RBFDeformer(centres, values, phi="r")(points)
    ref = RBFInterpolator(centres, values, kernel="linear", degree=1)(points)
    np.testing.assert_allclose(ours, ref, atol=1e-8)


def test_exp64_kernel_is_the_thesis_function():
    # Four centres: with values only on one centre the interpolant is c . phi + affine; check the
    # kernel through the linear system, S(p) - affine = sum c_i exp(-|p - p_i| / 64).
    rng = np.random.default_rng(3)
    centres = _face_like_centres(rng, 8)
    values = rng.normal(size=(8, 3))
    S = RBFDeformer(centres, values)
    p = np.array([[10.0, 20.0, 80.0]])
    expected = np.exp(-np.linalg.norm(p - centres, axis=1) / 64.0) @ S.coeffs + p @ S.affine[:3] + S.affine[3]
    np.testing.assert_allclose(S(p), expected, rtol=1e-13)
    # the side conditions P^T c = 0
    np.testing.assert_allclose(np.column_stack([centres, np.ones(8)]).T @ S.coeffs, 0.0, atol=1e-10)


def test_gauss16_kernel_is_the_gaussian_of_16_mm():
    rng = np.random.default_rng(3)
    centres = _face_like_centres(rng, 8)
    values = rng.normal(size=(8, 3))
    S = RBFDeformer(centres, values, phi="gauss16")
    p = np.array([[10.0, 20.0, 80.0]])
    r = np.linalg.norm(p - centres, axis=1)
    expected = np.exp(-(r / 16.0) ** 2) @ S.coeffs + p @ S.affine[:3] + S.affine[3]
    np.testing.assert_allclose(S(p), expected, rtol=1e-13)


def test_the_local_kernel_places_the_sliding_skin_nearer_on_the_procedural_head():
    """The generic head deformed to a subject's true markers, with each kernel: how far along
    the skin each wrinkle texel lands from its true point (the subject's smooth mesh at the same
    UV), pooled over the controls that make wrinkles. Measured on the tiny head (seed 0):
    0.81 mm with the thesis's kernel, 0.69 mm with gauss16."""
    from head_common import tiny_head

    from facedetail.geometry.surface_maps import uv_attribute, uv_texel_grid

    head = tiny_head()
    generic, generic_markers = head.generic_head()
    T = 256
    g_grid = uv_texel_grid(generic.uv, generic.faces, T)
    s_grid = uv_texel_grid(head.uv, head.faces, T)
    slide = {"exp64": [], "gauss16": []}
    for control in ("inner_brow_raiser", "outer_brow_raiser", "brow_lowerer", "cheek_raiser",
                    "nose_wrinkler", "lip_corner_puller", "lip_pucker"):
        g = head.geometry({control: 1.0})
        true, ok = uv_attribute(g.smooth, head.faces, s_grid)
        n = uv_attribute(g.normals_smooth, head.faces, s_grid)[0]
        n /= np.linalg.norm(n, axis=-1, keepdims=True) + 1e-12
        wrinkle = ok & (np.abs(uv_attribute(g.height[:, None], head.faces, s_grid)[0][..., 0])
                        > 0.02)
        for phi in slide:
            x = deform_mesh(generic.vertices, generic.vertices[generic_markers],
                            g.marker_positions, phi=phi)
            pos, seen = uv_attribute(x, generic.faces, g_grid)
            d = pos - true
            tangential = np.linalg.norm(d - np.sum(d * n, -1)[..., None] * n, axis=-1)
            slide[phi].append(tangential[wrinkle & seen])
    med = {phi: np.median(np.concatenate(v)) for phi, v in slide.items()}
    assert med["gauss16"] < 0.9 * med["exp64"]


def test_chunked_evaluation_equals_one_block():
    rng = np.random.default_rng(4)
    centres = _face_like_centres(rng)
    values = rng.normal(size=centres.shape)
    points = rng.uniform(-100, 100, size=(1001, 3))
    a = RBFDeformer(centres, values, chunk=64)(points)
    b = RBFDeformer(centres, values, chunk=10**6)(points)
    np.testing.assert_array_equal(a, b)


def test_deform_mesh_moves_sources_onto_destinations():
    rng = np.random.default_rng(5)
    src = _face_like_centres(rng)
    dst = src + rng.normal(scale=3.0, size=src.shape)
    vertices = np.vstack([src, rng.uniform(-100, 100, size=(200, 3))])
    out = deform_mesh(vertices, src, dst)
    assert out.shape == vertices.shape
    assert np.abs(out[: len(src)] - dst).max() <= 1e-9
    # no displacement -> no change
    np.testing.assert_allclose(deform_mesh(vertices, src, src), vertices, atol=1e-12)


def test_degenerate_centres_are_rejected():
    rng = np.random.default_rng(6)
    centres = _face_like_centres(rng)
    values = np.zeros_like(centres)
    dup = centres.copy()
    dup[7] = dup[3]
    with pytest.raises(InputError, match=r"rbf\.centres: centres 3 and 7 coincide"):
        RBFDeformer(dup, values)
    with pytest.raises(InputError, match="at least 4 centres"):
        RBFDeformer(centres[:3], values[:3])
    flat = centres.copy()
    flat[:, 2] = 5.0
    with pytest.raises(InputError, match="coplanar"):
        RBFDeformer(flat, values)
    with pytest.raises(InputError, match=r"rbf\.values"):
        RBFDeformer(centres, values[:-1])
    with pytest.raises(InputError, match=r"rbf\.phi"):
        RBFDeformer(centres, values, phi="gauss")
    with pytest.raises(InputError, match=r"rbf\.points"):
        RBFDeformer(centres, values)(np.zeros((4, 2)))
    with pytest.raises(InputError, match=r"rbf\.dst_points"):
        deform_mesh(centres, centres, centres[:-1])


def test_precomputed_mesh_deformer_equals_deform_mesh():
    rng = np.random.default_rng(7)
    src = _face_like_centres(rng)
    vertices = np.vstack([src, rng.uniform(-100, 100, size=(300, 3))])
    deformer = MeshDeformer(vertices, src)
    for _ in range(3):
        dst = src + rng.normal(scale=3.0, size=src.shape)
        np.testing.assert_allclose(deformer(dst), deform_mesh(vertices, src, dst), atol=1e-9)
        assert np.abs(deformer(dst)[: len(src)] - dst).max() <= 1e-9
    with pytest.raises(InputError, match=r"rbf\.dst_points"):
        deformer(src[:-1])


def test_similarity_recovers_a_known_similarity():
    from facedetail.geometry.similarity import similarity

    rng = np.random.default_rng(4)
    src = rng.normal(0, 40, (10, 3))
    c, s_ = np.cos(-0.7), np.sin(-0.7)
    R = np.array([[1, 0, 0], [0, c, -s_], [0, s_, c]])
    s, Rf, t = similarity(src, 0.9 * src @ R.T + [1.0, 2.0, -3.0])
    assert abs(s - 0.9) < 1e-9 and np.allclose(Rf, R) and np.allclose(t, [1.0, 2.0, -3.0])


def test_deform_similar_is_the_similarity_far_from_the_markers_and_exact_at_them():
    """rbf.deform_similar: markers moved by a similarity move every vertex by it (no kernel
    left over); one marker moved alone moves its own point exactly, and a point 4σ from every
    marker by the similarity fitted to all of them and nothing more."""
    from facedetail.geometry.similarity import similarity
    from facedetail.synthesis.rbf import deform_similar

    rng = np.random.default_rng(3)
    src = rng.uniform(-60, 60, (12, 3))
    far = np.array([[0.0, 0.0, 400.0], [300.0, -200.0, 0.0]])          # > 4σ from every marker
    pts = np.vstack([src, rng.uniform(-60, 60, (50, 3)), far])
    c, s_ = np.cos(0.3), np.sin(0.3)
    R = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    dst = 1.1 * src @ R.T + [5.0, -3.0, 2.0]
    np.testing.assert_allclose(deform_similar(pts, src, dst), 1.1 * pts @ R.T + [5.0, -3.0, 2.0],
                               atol=1e-6)
    moved = src.copy()
    moved[0] += [0.0, -25.0, 0.0]                                       # a dropped chin
    out = deform_similar(pts, src, moved)
    np.testing.assert_allclose(out[:12], moved, atol=1e-6)
    # 4σ from every marker the kernels have faded: the head moves by the similarity alone
    sc, Rs, ts = similarity(src, moved)
    np.testing.assert_allclose(out[-2:], sc * far @ Rs.T + ts, atol=1e-6)
    assert np.linalg.norm(out[-2:] - far, axis=1).min() > 1.0     # which is not the identity
    with pytest.raises(InputError, match="affine"):      # r is not definite: it needs one
        RBFDeformer(src, moved - src, phi="r", affine=False)


def test_robust_rigid_recovers_the_motion_of_the_points_that_moved_together():
    """similarity.robust_rigid: 16 points moved rigidly and 4 moved 25 mm on their own (a
    dropped jaw's markers). Least squares (rigid) is pulled off by the four; the Cauchy
    reweighting finds the sixteen, and the final fit to them alone their motion exactly."""
    from facedetail.geometry.similarity import rigid, robust_rigid

    rng = np.random.default_rng(5)
    src = rng.uniform(-60, 60, (20, 3))
    c, s_ = np.cos(0.2), np.sin(0.2)
    R = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]])
    t = np.array([3.0, -1.0, 4.0])
    dst = src @ R.T + t
    dst[:4] += [0.0, -25.0, 5.0]
    R_ls, t_ls = rigid(src, dst)
    R_rb, t_rb = robust_rigid(src, dst)
    err_ls = np.abs(src[4:] @ R_ls.T + t_ls - dst[4:]).max()
    err_rb = np.abs(src[4:] @ R_rb.T + t_rb - dst[4:]).max()
    assert err_ls > 2.0              # least squares misplaces the points that did not move
    assert err_rb < 1e-9
    # a weight of zero drops a point altogether
    R_w, t_w = rigid(src, dst, np.r_[np.zeros(4), np.ones(16)])
    np.testing.assert_allclose(src[4:] @ R_w.T + t_w, dst[4:], atol=1e-9)


def test_rigid_gauss16_keeps_the_neutral_size_where_sim_gauss16_grows_it():
    """rbf.deform_similar with a reference (rigid_gauss16): the neutral's markers are the
    generic's under a similarity; the expression moves the four lowest 25 mm down and the whole
    face rigidly. A point 4σ from every marker (the scalp) lands where the neutral's similarity
    and the rigid motion put it; sim_gauss16, fitted to the spread markers, moves it by more
    than a millimetre. At the markers both are exact."""
    from facedetail.geometry.similarity import similarity
    from facedetail.synthesis.rbf import deform, deform_similar

    rng = np.random.default_rng(6)
    src = rng.uniform(-50, 50, (20, 3))
    far = np.array([[0.0, 250.0, 0.0], [0.0, 0.0, -300.0]])            # > 4σ from every marker
    pts = np.vstack([src, far])
    neutral = 1.05 * src + [2.0, 0.0, -1.0]
    c, s_ = np.cos(0.1), np.sin(0.1)
    R = np.array([[1, 0, 0], [0, c, -s_], [0, s_, c]])
    t = np.array([0.0, 1.0, 2.0])
    expr = neutral.copy()
    expr[np.argsort(src[:, 1])[:4]] += [0.0, -25.0, 0.0]             # the four lowest drop
    expr = expr @ R.T + t
    out = deform_similar(pts, src, expr, reference=neutral)
    np.testing.assert_allclose(out[:20], expr, atol=1e-6)
    truth = (1.05 * far + [2.0, 0.0, -1.0]) @ R.T + t
    np.testing.assert_allclose(out[-2:], truth, atol=1e-6)
    sim = deform_similar(pts, src, expr)
    assert np.abs(sim[-2:] - truth).max() > 1.0
    s_sim, _, _ = similarity(src, expr)
    assert s_sim > 1.05 + 0.01                    # the spread markers grow the similarity
    np.testing.assert_allclose(deform(pts, src, expr, "rigid_gauss16", neutral), out)
    np.testing.assert_allclose(deform(pts, src, expr, "rigid_gauss16"), sim)  # the neutral
    with pytest.raises(InputError, match=r"rbf\.reference"):
        deform_similar(pts, src, expr, reference=neutral[:-1])
