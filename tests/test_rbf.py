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


@pytest.mark.parametrize("phi", ["exp64", "exp16", "r"])
def test_interpolates_the_values_at_the_centres(phi):
    rng = np.random.default_rng(0)
    centres = _face_like_centres(rng)
    values = rng.normal(scale=5.0, size=centres.shape)
    S = RBFDeformer(centres, values, phi=phi)
    assert np.abs(S(centres) - values).max() <= 1e-9  # mm


@pytest.mark.parametrize("phi", ["exp64", "exp16", "r"])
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


def test_exp16_kernel_is_the_thesis_function_with_a_quarter_of_its_reach():
    rng = np.random.default_rng(3)
    centres = _face_like_centres(rng, 8)
    values = rng.normal(size=(8, 3))
    S = RBFDeformer(centres, values, phi="exp16")
    p = np.array([[10.0, 20.0, 80.0]])
    expected = np.exp(-np.linalg.norm(p - centres, axis=1) / 16.0) @ S.coeffs + p @ S.affine[:3] + S.affine[3]
    np.testing.assert_allclose(S(p), expected, rtol=1e-13)


def _marker_grid(step=28.0):
    """5 x 5 centres on a face-sized patch of the sphere r = 95 mm, ``step`` mm apart (the markers'
    spacing), as (N, 3), with their (x, y)."""
    xs = np.arange(-2 * step, 2 * step + 0.1, step)
    x, y = np.meshgrid(xs, xs)
    x, y = x.ravel(), y.ravel()
    return np.column_stack([x, y, np.sqrt(95.0 ** 2 - x ** 2 - y ** 2)])


def _local_slide(p, centre=(0.0, 0.0), radius=30.0, amp=6.0):
    """A skin slide of ``amp`` mm upwards (+y) at ``centre`` fading to 0 at ``radius`` mm by
    Wendland's C2 function (1 - r)^4 (4r + 1): compact, like a muscle pulling its skin."""
    r = np.hypot(p[:, 0] - centre[0], p[:, 1] - centre[1]) / radius
    w = np.where(r < 1, (1 - np.minimum(r, 1)) ** 4 * (4 * r + 1), 0.0)
    return np.column_stack([0 * w, amp * w, 0 * w])


@pytest.mark.parametrize("centre, factor", [((0.0, 0.0), 0.85), ((28.0, 0.0), 0.85),
                                            ((0.0, 28.0), 0.85), ((14.0, 0.0), 1.05)])
def test_the_local_kernel_follows_a_local_skin_slide_where_the_skin_moves(centre, factor):
    """A compact slide (radius 24 mm) sampled at markers 28 mm apart, scored where the skin
    moves (inside its support, where a wrinkle forms). Centred on a marker, the thesis's kernel
    (reach 64 mm) flattens it between the markers and exp16 follows it closer (measured 0.76x);
    centred between markers, the two are alike (1.00x), so that case asks only no worse."""
    centres = _marker_grid()
    rng = np.random.default_rng(6)
    xy = rng.uniform(-56, 56, size=(8000, 2))
    points = np.column_stack([xy, np.sqrt(95.0 ** 2 - (xy ** 2).sum(1))])
    true = _local_slide(points, centre, radius=24.0)
    moving = np.linalg.norm(true, axis=1) > 0
    err = {phi: np.linalg.norm(RBFDeformer(centres, _local_slide(centres, centre, radius=24.0),
                                           phi=phi)(points) - true, axis=1)[moving].mean()
           for phi in ("exp64", "exp16")}
    assert err["exp16"] < factor * err["exp64"]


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
