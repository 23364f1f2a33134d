"""Coarse-guided normal recovery against the thesis on closed-form scenes with wrinkle grooves,
a non-uniform albedo, sensor noise and an imperfect coarse geometry."""

import numpy as np
import pytest
from analytic_shading import (
    angular_error_deg,
    grid,
    groove_slopes,
    normals_from_slopes,
    render,
    sphere_slopes,
    unit,
)
from scipy.ndimage import binary_erosion

from facedetail.acquisition.normal_methods import NORMAL_METHODS
from facedetail.acquisition.normals_guided import recover_normals_guided
from facedetail.errors import InputError

SIZE, RADIUS = 128, 60.0
L = unit([0.35, -0.3, -0.89])


def _scene(convex, *, coarse="perturbed", seed=0):
    x, y = grid(SIZE)
    zx, zy, disc = sphere_slopes(SIZE, RADIUS, convex=convex)
    gx, gy, grooves = groove_slopes(SIZE, width=2.5, depth=1.5, spacing=12.0)
    n_true = normals_from_slopes(zx + gx, zy + gy)
    if coarse == "perturbed":   # wrong radius and a low-frequency error, no wrinkles
        cx, cy, _ = sphere_slopes(SIZE, 1.08 * RADIUS, convex=convex)
        n_coarse = normals_from_slopes(cx + 0.05 * np.sin(y / 25), cy + 0.05 * np.cos(x / 30))
    else:                       # the smooth sphere itself
        n_coarse = normals_from_slopes(zx, zy)
    albedo = 0.6 + 0.25 * np.sin(x / 17 + 0.3) * np.cos(y / 23)
    img = render(n_true, L, albedo=albedo, noise=0.005, rng=np.random.default_rng(seed))
    scored = binary_erosion(disc, iterations=4) & (np.sum(n_true * L, axis=2) > 0.1)
    return img, disc, n_true, n_coarse, scored, grooves


def _errors(convex, coarse="perturbed"):
    img, disc, n_true, n_coarse, scored, grooves = _scene(convex, coarse=coarse)
    out = {}
    for name, fn in NORMAL_METHODS.items():
        N, valid = fn(img, L, disc, n_coarse)
        assert valid[scored].mean() > 0.97, (name, valid[scored].mean())
        e = angular_error_deg(N, n_true)
        out[name] = (np.median(e[scored & valid]), np.median(e[scored & valid & grooves]))
    e = angular_error_deg(n_coarse, n_true)
    out["coarse"] = (np.median(e[scored]), np.median(e[scored & grooves]))
    return out


def _fmt(out):
    return ", ".join(f"{k}: median {a:.2f} deg (grooves {b:.2f})" for k, (a, b) in out.items())


def test_convex_sphere_with_wrinkles_beats_the_thesis():
    out = _errors(convex=True)
    msg = _fmt(out)
    # Measured: thesis 81.7 / 85.4 (grooves), coarse_guided 6.3 / 6.4, cone 8.9 / 9.4,
    # the coarse input 10.3 / 10.9.
    assert out["coarse_guided"][1] < out["thesis"][1] / 8, msg
    assert out["coarse_guided_cone"][1] < out["thesis"][1] / 5, msg
    assert out["coarse_guided"][1] < 0.75 * out["coarse"][1], msg   # it adds the detail
    assert out["coarse_guided"][0] < out["coarse_guided_cone"][0], msg


def test_concave_bowl_with_wrinkles_beats_the_thesis():
    out = _errors(convex=False)
    msg = _fmt(out)
    # Measured: thesis 39.4 / 42.3 (the albedo breaks it), coarse_guided 6.4 / 6.4.
    assert out["coarse_guided"][1] < out["thesis"][1] / 4, msg
    assert out["coarse_guided"][1] < 0.75 * out["coarse"][1], msg


def test_with_an_exact_coarse_surface_the_wrinkles_are_recovered():
    out = _errors(convex=True, coarse="exact")
    msg = _fmt(out)
    # The coarse normals miss only the wrinkles (8.9 deg in the grooves); measured 3.3 deg.
    assert out["coarse_guided"][1] < 0.5 * out["coarse"][1], msg


def test_unknown_light_intensity_does_not_matter():
    img, disc, _, n_coarse, _, _ = _scene(True)
    N1, v1 = recover_normals_guided(img, L, disc, n_coarse)
    N2, v2 = recover_normals_guided(img * 7.5, L, disc, n_coarse)
    assert np.array_equal(v1, v2) and np.abs(N1 - N2).max() < 1e-3


def test_outputs_are_unit_and_masked():
    img, disc, _, n_coarse, _, _ = _scene(True)
    N, valid = recover_normals_guided(img, L, disc, n_coarse, solver="cone")
    assert N.dtype == np.float32 and np.allclose(np.linalg.norm(N[disc], axis=1), 1, atol=1e-5)
    assert np.all(N[~disc] == 0) and not valid[~disc].any()
    assert np.all(N[disc][:, 2] < 0)


@pytest.mark.parametrize("change, match", [
    (dict(coarse_normals=np.zeros((5, 5, 3))), "coarse_normals"),
    (dict(flip_coarse=True), "camera-facing"),
    (dict(solver="magic"), "solver"),
    (dict(image=np.zeros((SIZE, SIZE, 3), np.float32)), "no shading contrast"),
])
def test_bad_input(change, match):
    img, disc, _, n_coarse, _, _ = _scene(True)
    args = dict(image=img, light_dir=L, mask=disc, coarse_normals=n_coarse)
    if change.pop("flip_coarse", False):
        args["coarse_normals"] = -n_coarse
    args.update(change)
    with pytest.raises(InputError, match=match):
        recover_normals_guided(**args)


def test_conjugate_gradient_matches_a_direct_solve():
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from facedetail.acquisition.normals_guided import conjugate_gradient
    rng = np.random.default_rng(3)
    B = sp.random(300, 300, density=0.02, random_state=4)
    A = (B @ B.T + 0.1 * sp.identity(300)).tocsr()
    b = rng.normal(size=300)
    x = conjugate_gradient(A, b, lambda r: r / A.diagonal(), rtol=1e-10, maxiter=5000)
    assert np.abs(x - spla.spsolve(A.tocsc(), b)).max() < 1e-6


def _record_systems(monkeypatch):
    """Record (A, b, x, preconditioner calls) of every CG solve in the guided solver."""
    import facedetail.acquisition.normals_guided as ng
    solves, cg = [], ng.conjugate_gradient

    def recording(A, b, precondition, **kw):
        calls = [0]

        def counted(r):
            calls[0] += 1
            return precondition(r)
        x = cg(A, b, counted, **kw)
        solves.append((A, b, x, calls[0]))
        return x
    monkeypatch.setattr(ng, "conjugate_gradient", recording)
    return solves


@pytest.mark.parametrize("rtol", [1e-3, 1e-4, 1e-10])
def test_each_gauss_newton_step_matches_a_direct_solve(monkeypatch, rtol):
    import scipy.sparse.linalg as spla
    solves = _record_systems(monkeypatch)
    img, disc, _, n_coarse, _, _ = _scene(True)
    recover_normals_guided(img, L, disc, n_coarse, rtol=rtol)
    assert len(solves) == 3
    for A, b, x, calls in solves:
        assert np.linalg.norm(A @ x - b) <= rtol * np.linalg.norm(b)
        exact = spla.spsolve(A.tocsc(), b)
        err = x - exact
        assert np.sqrt(err @ (A @ err) / (exact @ (A @ exact))) < 30 * rtol
        assert calls < (20 if rtol >= 1e-4 else 40), calls    # multigrid: Jacobi needs hundreds


def test_multigrid_on_awkward_domains():
    """Thin lines, isolated pixels and a domain without coarse nodes: still an SPD
    preconditioner that CG turns into the direct solution."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from facedetail.acquisition.normals_guided import _Multigrid, _operators, conjugate_gradient
    rng = np.random.default_rng(5)
    blob = rng.random((90, 70)) < 0.7
    line = np.zeros((40, 40), bool)
    line[7, 3:37] = True                     # odd row: no pixel at an even (row, column)
    for domain, coarsest in ((blob, 50), (line, 4)):
        mg = _Multigrid(domain, coarsest=coarsest)
        Gx, Gy, D = _operators(mg.idx)
        N = Gx.shape[0]
        J = sp.diags(rng.normal(size=N)) @ Gx + sp.diags(rng.normal(size=N)) @ Gy
        A = (J.T @ sp.diags(rng.random(N)) @ J + 0.003 * (D.T @ D)
             + 1e-4 * sp.identity(N)).tocsr()
        M = mg.preconditioner(A)
        r1, r2 = rng.normal(size=(2, N))
        assert abs(r1 @ M(r2) - r2 @ M(r1)) < 1e-5 * np.linalg.norm(r1) * np.linalg.norm(M(r2))
        assert r1 @ M(r1) > 0
        b = rng.normal(size=N)
        x = conjugate_gradient(A, b, M, rtol=1e-10, maxiter=200)
        assert np.abs(x - spla.spsolve(A.tocsc(), b)).max() < 1e-6 * np.abs(x).max()


def test_a_dropped_preconditioner_frees_its_matrices_at_once():
    """No reference cycle: the V-cycle's matrices (~150 MB a Gauss-Newton step at 1024²) go with
    its last reference, without waiting for Python's cyclic garbage collector."""
    import gc
    import weakref

    import scipy.sparse as sp

    from facedetail.acquisition.normals_guided import _Multigrid, _operators
    _, disc, _, _, _, _ = _scene(True)
    mg = _Multigrid(disc, coarsest=50)
    Gx, Gy, D = _operators(mg.idx)
    A = (Gx.T @ Gx + Gy.T @ Gy + D.T @ D + 1e-3 * sp.identity(Gx.shape[0])).tocsr()
    gc.disable()
    try:
        M = mg.preconditioner(A)
        M(np.ones(A.shape[0]))
        level0 = weakref.ref(M.ops[0][0])
        del M
        assert level0() is None
    finally:
        gc.enable()


def test_multigrid_colours_never_couple():
    """Gauss-Seidel updates a colour at once: no level's operator may couple two unknowns of one
    colour (every Galerkin stencil must stay within 5 x 5 nodes)."""
    import scipy.sparse as sp

    from facedetail.acquisition.normals_guided import _Multigrid, _operators
    _, disc, _, _, _, _ = _scene(True)
    mg = _Multigrid(disc, coarsest=50)
    assert len(mg.levels) >= 3
    Gx, Gy, D = _operators(mg.idx)
    rng = np.random.default_rng(6)
    J = sp.diags(rng.normal(size=Gx.shape[0])) @ Gx + sp.diags(rng.normal(size=Gx.shape[0])) @ Gy
    A = (J.T @ J + D.T @ D).tocsr()
    for P, R, bounds in mg.levels:
        C = A.tocoo()
        colour = np.searchsorted(bounds, np.arange(A.shape[0]), side="right")
        off = C.row != C.col
        assert not np.any(colour[C.row[off]] == colour[C.col[off]])
        A = (R @ A @ P).tocsr()
        assert P.shape[1] == A.shape[0] and np.allclose(P.sum(axis=1)[P.getnnz(axis=1) > 0], 1)


def _reshade_groove_errors(*, coarse, albedo):
    """Median groove error (deg) without and with one reshade pass, on the convex sphere."""
    x, y = grid(SIZE)
    zx, zy, disc = sphere_slopes(SIZE, RADIUS, convex=True)
    gx, gy, grooves = groove_slopes(SIZE, width=2.5, depth=1.5, spacing=12.0)
    n_true = normals_from_slopes(zx + gx, zy + gy)
    if coarse == "exact":
        n_coarse = normals_from_slopes(zx, zy)
    else:
        cx, cy, _ = sphere_slopes(SIZE, 1.08 * RADIUS, convex=True)
        n_coarse = normals_from_slopes(cx + 0.05 * np.sin(y / 25), cy + 0.05 * np.cos(x / 30))
    if albedo == "freckles":   # sparse 10 % brighter dots, as the procedural skin has
        a = 0.6 * (1 + 0.1 * (np.random.default_rng(1).random((SIZE, SIZE)) < 0.05))
    else:                      # a smooth +-40 % gradient, as in _scene
        a = 0.6 + 0.25 * np.sin(x / 17 + 0.3) * np.cos(y / 23)
    img = render(n_true, L, albedo=a, noise=0.005, rng=np.random.default_rng(0))
    scored = binary_erosion(disc, iterations=4) & (np.sum(n_true * L, axis=2) > 0.1) & grooves
    out = []
    for reshade in (0, 1):
        N, valid = recover_normals_guided(img, L, disc, n_coarse, reshade=reshade)
        out.append(float(np.median(angular_error_deg(N, n_true)[scored & valid])))
    return out


def test_reshade_keeps_the_grooves_depth_on_a_close_coarse_surface():
    # Measured: 2.85 -> 2.72 deg in the grooves (freckled albedo, exact wrinkle-free surface).
    once, again = _reshade_groove_errors(coarse="exact", albedo="freckles")
    assert again < once - 0.08, (once, again)


def test_reshade_reinforces_the_first_pass_where_it_took_albedo_for_shape():
    # The finding kept beside the variant (normals_guided.py): far from the coarse surface, or
    # with a smooth albedo gradient, the second scale absorbs less of what the first pass got
    # wrong. Measured: 6.30 -> 6.57 deg (perturbed surface, gradient albedo); 3.50 -> 4.33
    # (exact surface, gradient albedo).
    for coarse in ("perturbed", "exact"):
        once, again = _reshade_groove_errors(coarse=coarse, albedo="gradient")
        assert again > once + 0.1, (coarse, once, again)


@pytest.mark.parametrize("bad", [-1, 1.5, True, "1"])
def test_reshade_must_be_a_count(bad):
    img, disc, _, n_coarse, _, _ = _scene(True)
    with pytest.raises(InputError, match="reshade"):
        recover_normals_guided(img, L, disc, n_coarse, reshade=bad)


def _depth_scene(noise_px, albedo="freckles"):
    """The convex sphere with grooves, its exact wrinkle-free surface as the coarse one, and the
    detail's heights over the coarse surface as a stereo would measure them: blurred over 1.5 px,
    with Gaussian noise of ``noise_px``. ``albedo``: sparse 10 % brighter dots (the procedural
    skin's kind) or the smooth +-40 % gradient of _scene."""
    from scipy.ndimage import gaussian_filter

    x, y = grid(SIZE)
    zx, zy, disc = sphere_slopes(SIZE, RADIUS, convex=True)
    gx, gy, grooves = groove_slopes(SIZE, width=2.5, depth=1.5, spacing=12.0)
    n_true = normals_from_slopes(zx + gx, zy + gy)
    n_coarse = normals_from_slopes(zx, zy)
    # the heights whose slopes groove_slopes gives (defaults: angle 20 deg, bumps 0.6)
    a, f = np.radians(20.0), 2 * np.pi / 23.0
    s = x * np.cos(a) + y * np.sin(a)
    d = s - np.round(s / 12.0) * 12.0
    height = -1.5 * np.exp(-d ** 2 / (2 * 2.5 ** 2)) + 0.6 * np.sin(f * x) * np.sin(f * y)
    measured = gaussian_filter(height, 1.5) + np.random.default_rng(3).normal(0, noise_px,
                                                                              height.shape)
    if albedo == "freckles":
        rho = 0.6 * (1 + 0.1 * (np.random.default_rng(1).random((SIZE, SIZE)) < 0.05))
    else:
        rho = 0.6 + 0.25 * np.sin(x / 17 + 0.3) * np.cos(y / 23)
    img = render(n_true, L, albedo=rho, noise=0.005, rng=np.random.default_rng(0))
    scored = binary_erosion(disc, iterations=4) & (np.sum(n_true * L, axis=2) > 0.1)
    return img, disc, n_true, n_coarse, np.where(disc, measured, np.nan), scored & grooves


def _depth_groove_errors(albedo):
    img, disc, n_true, n_coarse, depth, scored = _depth_scene(0.1, albedo)
    err = {}
    for name, method, kw in (("reshade", "coarse_guided_reshade", {}),
                             ("no depths", "coarse_guided_depth", {}),
                             ("depths", "coarse_guided_depth", {"depth": depth})):
        N, valid = NORMAL_METHODS[method](img, L, disc, n_coarse, **kw)
        err[name] = float(np.median(angular_error_deg(N, n_true)[scored & valid]))
    return err


def test_measured_depths_let_the_shading_solve_keep_more_of_the_grooves():
    """The stereo's heights (blurred and noisy, as the plane sweep gives them) as a weak data
    term, on freckled skin. Measured (median groove error): 2.72 deg for coarse_guided_reshade,
    2.07 for coarse_guided_depth with the depths (noise 0.1 px), 2.76 without them."""
    err = _depth_groove_errors("freckles")
    assert err["depths"] < 0.85 * err["reshade"], err
    assert err["depths"] < 0.85 * err["no depths"], err


def test_without_depths_the_wider_low_pass_takes_a_smooth_albedo_gradient_for_shape():
    """The finding kept beside the variant (normal_methods.DEPTH_PARAMETERS): its wider low-pass
    and lighter smoothing are only safe with the depths. On the smooth +-40 % gradient,
    measured: 8.33 deg without the depths, 4.13 with them, 4.33 for coarse_guided_reshade."""
    err = _depth_groove_errors("gradient")
    assert err["no depths"] > 1.5 * err["reshade"], err
    assert err["depths"] < err["reshade"], err


def test_no_depth_term_is_the_solve_without_depths():
    img, disc, _, n_coarse, depth, _ = _depth_scene(noise_px=0.1)
    plain, _ = recover_normals_guided(img, L, disc, n_coarse, reshade=1)
    unweighted, _ = recover_normals_guided(img, L, disc, n_coarse, reshade=1, depth=depth,
                                           depth_weight=0.0)
    np.testing.assert_array_equal(plain, unweighted)
    with pytest.raises(InputError, match="depth"):
        recover_normals_guided(img, L, disc, n_coarse, depth=depth[:-1], depth_weight=1e-3)


def test_depth_detail_px_is_the_height_over_the_coarse_surface_in_pixels():
    from facedetail.acquisition.normals_guided import depth_detail_px

    coarse = np.array([[500.0, 400.0, 0.0], [250.0, 500.0, 500.0]])
    measured = np.array([[501.0, 399.0, 480.0], [250.5, 0.0, np.nan]])
    got = depth_detail_px(measured, coarse, focal_px=2000.0)
    np.testing.assert_allclose(got[0, :2], [1.0 * 2000 / 500, -1.0 * 2000 / 400])
    assert got[1, 0] == pytest.approx(0.5 * 2000 / 250)
    assert np.isnan(got[0, 2]) and np.isnan(got[1, 1]) and np.isnan(got[1, 2])
    with pytest.raises(InputError, match="depth"):
        depth_detail_px(measured[:, :2], coarse, 2000.0)
