import numpy as np
from analytic_shading import normals_from_slopes, render, sphere_slopes, unit

from facedetail.acquisition.normal_methods import NORMAL_METHODS
from facedetail.acquisition.normals_thesis import recover_normals_thesis

L = unit([0.3, -0.2, -0.93])


def _scene():
    zx, zy, disc = sphere_slopes(48, 22.0, convex=False)
    n = normals_from_slopes(zx, zy)
    return render(n, L, albedo=0.7), disc, n


def test_every_method_has_the_uniform_signature():
    img, disc, n = _scene()
    assert {"thesis", "coarse_guided", "coarse_guided_cone"} <= set(NORMAL_METHODS)
    for name, fn in NORMAL_METHODS.items():
        N, valid = fn(img, L, disc, n)
        assert N.shape == img.shape and N.dtype == np.float32, name
        assert valid.shape == disc.shape and valid.dtype == bool and valid[disc].mean() > 0.8, name


def test_thesis_entry_ignores_the_coarse_normals():
    img, disc, n = _scene()
    N1, v1 = NORMAL_METHODS["thesis"](img, L, disc, -n)
    N2, v2 = recover_normals_thesis(img, L, disc)
    assert np.array_equal(N1, N2) and np.array_equal(v1, v2)


def test_guided_methods_keep_an_exact_coarse_surface_without_detail():
    # The image is exactly the coarse surface's shading: nothing to add.
    img, disc, n = _scene()
    for name in ("coarse_guided", "coarse_guided_cone"):
        N, valid = NORMAL_METHODS[name](img, L, disc, n)
        err = np.degrees(np.arccos(np.clip(np.sum(N * n, axis=2), -1, 1)))[valid]
        assert np.median(err) < 0.5, (name, np.median(err))
