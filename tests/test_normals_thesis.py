"""The thesis's normal recovery (Eq. (1)-(2)) on closed-form Lambertian scenes."""

import numpy as np
import pytest
from analytic_shading import (
    angular_error_deg,
    grid,
    normals_from_slopes,
    render,
    sphere_slopes,
    unit,
)
from scipy.ndimage import binary_erosion

from facedetail.acquisition.normals_thesis import masked_gradient, recover_normals_thesis
from facedetail.errors import InputError

SIZE, RADIUS = 96, 45.0
# 30 degrees off the view axis, towards the upper left (camera frame: y down, light on -z side).
L = unit([-0.5 * np.cos(0.6), -0.5 * np.sin(0.6), -np.cos(np.radians(30))])


def _sphere_case(convex):
    zx, zy, disc = sphere_slopes(SIZE, RADIUS, convex=convex)
    n = normals_from_slopes(zx, zy)
    img = render(n, L)          # attached shadow in the mask: I_min = 0, I_max = 1
    N, valid = recover_normals_thesis(img, L, disc)
    lit = binary_erosion(disc, iterations=3) & (np.sum(n * L, axis=2) > 0.05)
    err = angular_error_deg(N, n)[lit & valid]
    return err, valid, lit, N


def test_convex_sphere_is_mirrored_across_the_light():
    err, valid, lit, _ = _sphere_case(convex=True)
    assert valid[lit].mean() > 0.99
    # Finding: the tilt goes towards the image gradient, i.e. towards the highlight, while a
    # convex surface's normal tilts away from it. Mean error about 90 degrees.
    assert err.mean() > 70.0, f"thesis on a convex sphere: mean error {err.mean():.1f} deg, " \
                              f"median {np.median(err):.1f} deg"


def test_concave_bowl_is_recovered():
    err, valid, lit, _ = _sphere_case(convex=False)
    assert valid[lit].mean() > 0.99
    # Measured: mean 0.01 deg, 95th percentile 0.04 deg (finite differences on 96 px).
    assert err.mean() < 0.1 and np.percentile(err, 95) < 0.3, \
        f"thesis on a concave bowl: mean {err.mean():.3f} deg, p95 {np.percentile(err, 95):.3f} deg"


def test_plane_gives_the_light_direction():
    # A tilted plane with a shadowed strip in the mask (I_min = 0 there, I_max = the plane):
    # C = 1 and S = 0 on the plane, so Eq. (2) gives N = L, not the plane's normal.
    x, _ = grid(64)
    n_plane = unit([0.3, -0.2, -1.0])
    n = np.broadcast_to(n_plane, (64, 64, 3)).copy()
    img = render(n, L)
    img[:, :8] = 0.0                        # the shadowed strip
    mask = np.ones((64, 64), bool)
    N, valid = recover_normals_thesis(img, L, mask)
    plane = np.zeros((64, 64), bool)
    plane[2:-2, 12:-2] = True
    assert valid[plane].all()
    assert np.abs(N[plane] - L).max() < 1e-6
    expected = np.degrees(np.arccos(n_plane @ L))
    err = angular_error_deg(N, n)[plane]
    assert np.allclose(err, expected, atol=1e-3), (err.mean(), expected)


def test_uniform_plane_has_no_contrast():
    # Without a darker pixel C = 0/0: the thesis gives no answer; we say so.
    n = np.broadcast_to(unit([0.3, -0.2, -1.0]), (32, 32, 3))
    with pytest.raises(InputError, match="no shading contrast"):
        recover_normals_thesis(render(n, L), L, np.ones((32, 32), bool))


def test_zero_gradient_pixels_fall_back_to_the_light():
    # In the attached shadow (C = 0, no gradient) N = L and the pixel is invalid.
    zx, zy, disc = sphere_slopes(SIZE, RADIUS, convex=True)
    n = normals_from_slopes(zx, zy)
    L60 = unit([-np.sin(np.radians(60)), 0.0, -np.cos(np.radians(60))])
    N, valid = recover_normals_thesis(render(n, L60), L60, disc)
    deep = binary_erosion(disc, iterations=3) & (np.sum(n * L60, axis=2) < -0.1)
    assert deep.sum() > 50 and not valid[deep].any()
    assert np.abs(N[deep] - L60).max() < 1e-6
    assert np.all(N[~disc] == 0) and not valid[~disc].any()


def test_masked_gradient_ignores_pixels_outside_the_mask():
    I = np.tile(np.arange(8.0) * 2.0, (4, 1))
    I[:, 5:] = 100.0                         # a jump outside the mask
    mask = np.zeros((4, 8), bool)
    mask[:, :5] = True
    gx, gy = masked_gradient(I, mask)
    assert np.allclose(gx[:, :5], 2.0) and np.allclose(gy, 0.0) and np.all(gx[:, 5:] == 0)


def test_normals_are_unit_and_per_pixel_light_is_accepted():
    zx, zy, disc = sphere_slopes(SIZE, RADIUS, convex=False)
    n = normals_from_slopes(zx, zy)
    img = render(n, L)
    N1, v1 = recover_normals_thesis(img, L, disc)
    N2, v2 = recover_normals_thesis(img, np.broadcast_to(L * 3.0, (SIZE, SIZE, 3)), disc)
    assert np.array_equal(v1, v2) and np.abs(N1 - N2).max() < 1e-6
    assert np.allclose(np.linalg.norm(N1[disc], axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("make, match", [
    (lambda img, m: (img[..., 0], L, m), r"\(H, W, 3\)"),
    (lambda img, m: (np.where(m[..., None], np.nan, img), L, m), "NaN"),
    (lambda img, m: (np.zeros_like(img), L, m), "no shading contrast"),
    (lambda img, m: (img, np.zeros(3), m), "non-zero"),
    (lambda img, m: (img, unit([0.2, 0.1, 0.9]), m), "behind the surface"),
    (lambda img, m: (img, L, m[:10]), "mask"),
    (lambda img, m: (img, L, np.zeros_like(m)), "no pixel"),
    (lambda img, m: (img, np.ones((5, 3)), m), "light_dir"),
])
def test_bad_input(make, match):
    zx, zy, disc = sphere_slopes(32, 14.0, convex=True)
    img = render(normals_from_slopes(zx, zy), L)
    with pytest.raises(InputError, match=match):
        recover_normals_thesis(*make(img, disc))
