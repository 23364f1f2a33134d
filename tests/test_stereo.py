"""Dense stereo and the dense fit: the rig's analytic sphere with the speckle frame (depth against
the closed form), a fit to a known surface, and the stage's refusals and fallback."""

import numpy as np
import pytest

from facedetail.acquisition.dense_coarse import (
    DenseCoarse,
    check_baselines,
    check_stereo_frames,
)
from facedetail.acquisition.dense_fit import fit_to_depth
from facedetail.acquisition.stereo import luminance, plane_sweep, zbuffer
from facedetail.errors import InputError
from facedetail.formats.capture_format import STEREO_KIND, VIEWS, read_capture
from synthetic_capture.rig.analytic import uv_sphere

RADIUS = 90.0   # the analytic head's


def sphere_depth(cam, radius: float, shape) -> np.ndarray:
    """Closed-form z-depth (H, W) of the sphere |X| = radius seen by ``cam`` (0 where missed)."""
    H, W = shape
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    d = cam.rays(np.stack([u.ravel(), v.ravel()], 1))          # unit world rays
    c = cam.centre_mm
    b = d @ c
    disc = b * b - (c @ c - radius ** 2)
    t = -b - np.sqrt(np.maximum(disc, 0))
    z = cam.depth(c + t[:, None] * d)
    return np.where(disc > 0, z, 0.0).reshape(H, W)


def facing(cam, true: np.ndarray) -> np.ndarray:
    """(H, W) bool: the front of the sphere (its normal within 53° of the camera's axis), away
    from the silhouette where the windows straddle the sky; ``true`` its sphere_depth."""
    n_z = np.zeros_like(true)
    ys, xs = np.nonzero(true > 0)
    p = cam.backproject(np.stack([xs, ys], 1).astype(float), true[ys, xs])
    n_z[ys, xs] = -(p / RADIUS) @ cam.forward
    return (true > 0) & (n_z > 0.6)


@pytest.fixture(scope="module")
def speckle_sphere(tmp_path_factory):
    """The analytic sphere at 192 px with the stereo frame (light.stereo_pattern = speckle)."""
    from conftest import SPHERE_SIZE

    import synthetic_capture.rig.analytic as analytic
    from synthetic_capture.capture import run_capture

    root = tmp_path_factory.mktemp("speckle") / "dataset"
    ov = {"cameras": {v: {"fov_deg": 16.0, "width": SPHERE_SIZE, "height": SPHERE_SIZE}
                      for v in VIEWS},
          "light": {"stereo_pattern": "speckle"}}
    run_capture(root, preset="tiny", heads=analytic, overrides=ov)
    return read_capture(root)


def test_speckle_frames_are_recorded_and_leave_the_ordinary_frames_as_they_were(
        speckle_sphere, sphere_dataset):
    plain = read_capture(sphere_dataset)
    assert speckle_sphere.has_kind(STEREO_KIND) and not plain.has_kind(STEREO_KIND)
    for e in plain.all_expressions:
        for v in VIEWS:
            # the same render of the ordinary frame (the projector's image of ones is uniform)
            a, b = plain.load_image(e, v, "exr"), speckle_sphere.load_image(e, v, "exr")
            assert np.abs(a - b).max() < 1e-5
            s = speckle_sphere.load_image(e, v, STEREO_KIND)
            assert s.shape == a.shape and np.abs(s - speckle_sphere.load_image(e, v)).mean() > 0.01


def sweep_inputs(cap, prior_radius: float):
    """The center view's plane-sweep inputs on the speckle sphere around a sphere prior of
    ``prior_radius``: (positional args of plane_sweep, the true depth (H, W), the prior's
    center z-buffer (H, W))."""
    cams = cap.cameras
    cam = cams["center"]
    lum = {v: luminance(cap.load_image(cap.neutral, v, STEREO_KIND)) for v in VIEWS}
    true = sphere_depth(cam, RADIUS, (cam.height, cam.width))
    prior = uv_sphere(prior_radius, 96, 48)
    zb = {v: zbuffer(prior.vertices, prior.faces, cams[v]) for v in VIEWS}
    seen = np.isfinite(zb["center"])
    args = (lum, cams, "center", np.where(seen, zb["center"], 0), seen,
            {v: zb[v] for v in ("left", "right")})
    return args, true, zb["center"]


def test_plane_sweep_recovers_the_sphere_from_a_prior_2mm_off(speckle_sphere):
    cam = speckle_sphere.cameras["center"]
    args, true, _ = sweep_inputs(speckle_sphere, RADIUS + 2.0)
    sd = plane_sweep(*args, offsets_mm=np.arange(-4.0, 4.001, 0.1), window=9)
    face = facing(cam, true)
    ok = sd.valid & face
    assert ok.sum() > 0.8 * face.sum()
    err = np.abs(sd.depth - true)[ok]
    # at 192 px the center/side pairs see 1 mm of depth as ~0.39 px of disparity: 0.2 mm is
    # 0.08 px, the sub-pixel precision of window matching; the prior was 2 mm off everywhere
    assert np.median(err) < 0.2
    assert np.percentile(err, 90) < 0.5


def test_plane_sweep_trusts_no_depth_on_a_textureless_image(speckle_sphere):
    cams = speckle_sphere.cameras
    cam = cams["center"]
    H, W = cam.height, cam.width
    flat = {v: np.full((H, W), 0.3, np.float32) for v in VIEWS}
    prior = sphere_depth(cam, RADIUS, (H, W))
    occ = {v: np.full((H, W), np.inf, np.float32) for v in ("left", "right")}
    sd = plane_sweep(flat, cams, "center", prior, prior > 0, occ,
                     offsets_mm=np.arange(-2.0, 2.001, 0.2), window=9)
    assert not sd.valid.any()


def test_a_pixels_sweep_limit_keeps_it_from_a_match_beyond_it(speckle_sphere):
    """limit_mm: the sphere 6 mm inside its prior is found where the limit reaches 8 mm (the
    same depths as with no limit); where it stops at 3 mm no depth lies beyond it (a peak at
    the limit is no peak): what is left there are faint peaks within it, never the sphere."""
    cam = speckle_sphere.cameras["center"]
    args, true, zc = sweep_inputs(speckle_sphere, RADIUS + 6.0)
    seen = np.isfinite(zc)
    kw = dict(offsets_mm=np.arange(-8.0, 8.001, 0.2), window=9)
    free = plane_sweep(*args, **kw)
    left = np.zeros(true.shape, bool)
    left[:, : cam.width // 2] = True
    held = plane_sweep(*args, **kw, limit_mm=np.where(left, 3.0, 8.0))
    front = seen & facing(cam, true)
    assert free.valid[front & left].mean() > 0.5
    assert np.median(np.abs(free.depth - true)[free.valid & front]) < 0.3
    # on the left no depth beyond 3 mm from the prior: never the sphere's, 6 mm away
    prior_z = np.where(seen, zc, 0)
    kept = held.valid & left
    assert np.abs(held.depth - prior_z)[kept].max() < 3.0
    np.testing.assert_array_equal(held.valid[~left], free.valid[~left])
    np.testing.assert_array_equal(held.depth[~left], free.depth[~left])


def test_the_first_plain_sweep_reaches_as_far_as_the_markers_moved(speckle_sphere, monkeypatch):
    """dense_coarse.PASSES["plain"][0] sweeps ±narrow_mm where the markers did not move (the
    neutral: everywhere) and up to ±range_mm where they moved by as much: the per-pixel limit
    is narrow_mm + the motion, rasterised from the head's vertices."""
    import facedetail.acquisition.dense_coarse as dc
    from facedetail.formats.mesh_io import read_ply

    first = dc.PASSES["plain"][0]
    assert first.narrow_mm is not None and first.narrow_mm < first.range_mm
    calls = []
    sweep = dc.plane_sweep
    monkeypatch.setattr(dc, "plane_sweep", lambda *a, **k: calls.append(k) or sweep(*a, **k))
    cap = speckle_sphere
    generic = read_ply(cap.root / cap.generic_head)
    images = {v: cap.load_image(cap.neutral, v) for v in VIEWS}
    stage = DenseCoarse(cap, generic.faces, "plain")
    stage.refine(cap.neutral, images, generic.vertices)
    assert calls[0]["limit_mm"] is None
    assert np.isclose(calls[0]["offsets_mm"].max(), first.narrow_mm, atol=1e-6)
    calls.clear()
    x = generic.vertices
    motion = np.where(x[:, 0] > 0, 2 * first.range_mm, 0.0)        # one half moved far
    stage.refine(cap.neutral, images, x, motion)
    lim, off = calls[0]["limit_mm"], calls[0]["offsets_mm"]
    assert np.isclose(off.max(), first.range_mm, atol=1e-6)
    on = np.isfinite(zbuffer(x, generic.faces, cap.cameras["center"]))
    assert set(np.round(np.unique(lim[on]), 3)) >= {first.narrow_mm, first.range_mm}
    assert lim[on].min() >= first.narrow_mm - 1e-4 and lim[on].max() <= first.range_mm + 1e-4


def test_marker_motion_is_the_markers_displacement_spread_over_the_head(speckle_sphere):
    """Reconstructor.marker_motion: a translation of every marker moves every vertex by its
    length (the RBF's affine part); one marker moved alone moves its own vertex by as much."""
    from facedetail.acquisition.reconstruct import ReconParams, Reconstructor

    rec = Reconstructor(speckle_sphere, ReconParams(method="stereo_coarse_guided", uv_size=64))
    images = rec.load_images(speckle_sphere.neutral)
    sm = rec.markers(speckle_sphere.neutral, images, None)
    x = rec.deformed_generic(sm)
    shift = np.array([1.0, -2.0, 2.0])                                 # 3 mm
    np.testing.assert_allclose(rec.marker_motion(sm, sm.positions_mm - shift, x), 3.0,
                               atol=1e-6)
    k = int(np.flatnonzero(sm.found)[0])
    moved = sm.positions_mm.copy()
    moved[k] -= [0.0, 0.0, 4.0]
    m = rec.marker_motion(sm, moved, x)
    assert abs(m[rec.marker_vertices[k]] - 4.0) < 1e-6
    others = rec.marker_vertices[sm.found][1:]
    assert np.abs(m[others]).max() < 1e-6


def test_dense_fit_moves_a_wrong_sphere_onto_the_true_one_despite_outliers(speckle_sphere):
    cam = speckle_sphere.cameras["center"]
    H, W = cam.height, cam.width
    depth = sphere_depth(cam, RADIUS, (H, W))
    rng = np.random.default_rng(0)
    bad = (rng.random((H, W)) < 0.1) & (depth > 0)
    noisy = np.where(bad, depth + rng.uniform(-5, 5, (H, W)), depth)   # 10 % gross errors
    start = uv_sphere(RADIUS, 96, 48)
    wobble = 1.0 + 0.015 * np.sin(3 * start.uv[:, 0] * 2 * np.pi)       # ±1.35 mm, smooth
    fit = fit_to_depth(start.vertices * wobble[:, None], start.faces, cam, noisy, depth > 0,
                       stride=1)
    r = np.linalg.norm(fit.vertices, axis=1)
    pix = cam.project(fit.vertices)
    facing = (-(fit.vertices / r[:, None]) @ cam.forward > 0.6) \
        & (pix[:, 0] > 2) & (pix[:, 0] < W - 3) & (pix[:, 1] > 2) & (pix[:, 1] < H - 3)
    before = np.abs(RADIUS * wobble - RADIUS)[facing]
    after = np.abs(r - RADIUS)[facing]
    assert before.mean() > 0.5
    assert after.mean() < 0.1 * before.mean()
    assert fit.stats()["median"] < 0.05


def test_the_stage_refuses_speckle_it_lacks_and_views_without_baseline(sphere_dataset):
    from dataclasses import replace

    cap = read_capture(sphere_dataset)
    with pytest.raises(InputError, match="speckle"):
        check_stereo_frames(cap, "speckle")
    assert check_stereo_frames(cap, "auto") == "plain"
    with pytest.raises(InputError, match="stereo_frames"):
        check_stereo_frames(cap, "laser")
    cams = dict(cap.cameras)
    cams["left"] = cams["center"]
    with pytest.raises(InputError, match=r"cameras\.left.*baseline"):
        check_baselines(replace(cap, cameras=cams))


def test_the_stage_falls_back_with_a_reason_when_stereo_covers_too_little(speckle_sphere):
    from facedetail.formats.mesh_io import read_ply

    cap = speckle_sphere
    generic = read_ply(cap.root / cap.generic_head)
    images = {v: cap.load_image(cap.neutral, v) for v in VIEWS}
    strict = DenseCoarse(cap, generic.faces, "speckle", min_coverage=0.999)
    res = strict.refine(cap.neutral, images, generic.vertices)
    assert res.vertices is None and "coarse head from the markers only" in res.reason
    assert res.summary()["stage"] == "markers" and "fallback" in res.summary()


def test_reconstruct_with_the_stereo_stage_records_it_and_brings_the_head_onto_the_sphere(
        speckle_sphere, tmp_path):
    import json

    from facedetail.acquisition.reconstruct import ReconParams, reconstruct
    from facedetail.formats.exr import read_exr
    from facedetail.formats.mesh_io import read_ply

    cap = speckle_sphere
    err = {}
    for m in ("coarse_guided", "stereo_coarse_guided"):
        out = tmp_path / m
        reconstruct(cap, ReconParams(method=m, uv_size=64, prototypes_only=True), out)
        doc = json.loads((out / "reconstruction.json").read_text())
        x = read_ply(out / cap.neutral / "coarse.ply").vertices
        cam = cap.cameras["center"]
        r = np.linalg.norm(x, axis=1)
        facing = -(x / r[:, None]) @ cam.forward > 0.6
        err[m] = float(np.abs(r - RADIUS)[facing].mean())
        entry = doc["expressions"][cap.neutral]
        layers = read_exr(out / cap.neutral / "center.exr")
        if m.startswith("stereo_"):
            assert entry["coarse"]["stage"] == "stereo"
            assert entry["coarse"]["stereo_frames"] == "speckle"
            assert entry["coarse"]["stereo_coverage"] > 0.5
            assert "stereo_depth" in layers and (layers["stereo_depth"] > 0).any()
        else:
            assert entry["coarse"] == {"stage": "markers"} and "stereo_depth" not in layers
    assert err["stereo_coarse_guided"] < 0.5 * err["coarse_guided"]


def test_asking_for_speckle_frames_a_capture_lacks_is_one_error_and_writes_nothing(
        sphere_dataset, tmp_path, capsys):
    from facedetail.cli import main

    out = tmp_path / "recon"
    code = main(["reconstruct", str(sphere_dataset), "--method", "stereo_coarse_guided",
                 "--stereo-frames", "speckle", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1
    assert "capture.json" in err[0] and "speckle" in err[0]
    assert not out.exists()


def test_the_side_mask_is_where_the_center_camera_grazes_and_the_side_sees_better(
        speckle_sphere):
    """side_mask on the sphere against the closed form: the left view's pixels whose sphere
    point faces the center camera with a cosine below the bound and the left camera better."""
    from facedetail.acquisition.dense_coarse import side_mask

    cams = speckle_sphere.cameras
    cam = cams["left"]
    sphere = uv_sphere(RADIUS, 96, 48)
    mask = side_mask(sphere.vertices, sphere.faces, cams, "left", 0.7)
    true = sphere_depth(cam, RADIUS, (cam.height, cam.width))
    ys, xs = np.nonzero(true > 0)
    p = cam.backproject(np.stack([xs, ys], 1).astype(float), true[ys, xs])
    n = p / RADIUS

    def facing(c):
        d = c.centre_mm - p
        return (n * d).sum(1) / np.linalg.norm(d, axis=1)
    fc, fv = facing(cams["center"]), facing(cam)
    inside = (fv > fc + 0.02) & (fc < 0.7 - 0.02) & (fv > 0.05)   # clear of the mask's edges
    outside = (fv < fc - 0.02) | (fc > 0.7 + 0.02)
    got = mask[ys, xs]
    assert inside.sum() > 500 and outside.sum() > 500
    assert got[inside].mean() > 0.97 and got[outside].mean() < 0.03
    from facedetail.acquisition.dense_coarse import SIDE_GRAZE, side_graze
    with pytest.raises(InputError, match="stereo_views"):
        side_graze("all", "speckle")
    assert side_graze("auto", "speckle") == side_graze("sides", "plain") == SIDE_GRAZE
    assert side_graze("auto", "plain") is side_graze("center", "speckle") is None


def test_the_side_views_bring_the_grazing_band_closer_than_the_center_view_alone(
        speckle_sphere):
    """From a prior 6 mm too wide in x (the face's sides are where the generic head is
    farthest off), the stage with the side views ends nearer the sphere where the center
    camera sees it at a grazing angle (cosine 0.25 to 0.6), and no farther on the front."""
    cap = speckle_sphere
    prior = uv_sphere(RADIUS, 96, 48)
    v = prior.vertices * [(RADIUS + 6.0) / RADIUS, 1.0, 1.0]
    images = {k: cap.load_image(cap.neutral, k) for k in VIEWS}
    d = cap.cameras["center"].centre_mm - v
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    cos = (n * d).sum(1) / np.linalg.norm(d, axis=1)
    graze, front = (cos > 0.25) & (cos < 0.6), cos > 0.8
    assert np.abs(np.linalg.norm(v, axis=1) - RADIUS)[graze].mean() > 1.5
    err = {}
    for name, sides in (("center", None), ("sides", 0.7)):
        x = DenseCoarse(cap, prior.faces, "speckle", sides=sides).refine(
            cap.neutral, images, v).vertices
        r = np.abs(np.linalg.norm(x, axis=1) - RADIUS)
        err[name] = (r[graze].mean(), r[front].mean())
    # measured 0.16 against 0.28 mm on the band, 0.096 against 0.093 on the front
    assert err["sides"][0] < 0.7 * err["center"][0]
    assert err["sides"][1] < err["center"][1] + 0.02


def test_the_depth_method_takes_the_speckle_stereos_depths_and_falls_back_on_ordinary_frames(
        speckle_sphere, tmp_path):
    """stereo_coarse_guided_depth uses the stereo's depths where it matched the speckle frames;
    where it matched the ordinary frames (too noisy for it) it runs coarse_guided_reshade
    instead and each expression records the degradation."""
    import json

    from facedetail.acquisition.normal_methods import DEPTH_FALLBACK
    from facedetail.acquisition.reconstruct import ReconParams, reconstruct
    from facedetail.formats.exr import read_exr

    cap = speckle_sphere
    normals, notes = {}, {}
    for m, frames in (("stereo_coarse_guided_reshade", "plain"),
                      ("stereo_coarse_guided_depth", "plain"),
                      ("stereo_coarse_guided_depth", "speckle")):
        out = tmp_path / f"{m}_{frames}"
        reconstruct(cap, ReconParams(method=m, uv_size=64, prototypes_only=True,
                                     stereo_frames=frames), out)
        doc = json.loads((out / "reconstruction.json").read_text())
        notes[m, frames] = [d for e in doc["expressions"].values() for d in e["degradations"]
                            if d.startswith("normals:")]
        normals[m, frames] = read_exr(out / cap.neutral / "center.exr")["normal"]
    n_prototypes = len(cap.expressions)
    assert notes["stereo_coarse_guided_reshade", "plain"] == []
    assert notes["stereo_coarse_guided_depth", "speckle"] == []
    fallback = notes["stereo_coarse_guided_depth", "plain"]
    assert len(fallback) == n_prototypes and all(DEPTH_FALLBACK in d and "plain" in d
                                                 for d in fallback)
    np.testing.assert_array_equal(normals["stereo_coarse_guided_depth", "plain"],
                                  normals["stereo_coarse_guided_reshade", "plain"])
    # on the speckle stereo the solve takes the depths: on one front, with and without them
    from facedetail.acquisition.normal_methods import NORMAL_METHODS
    from facedetail.acquisition.reconstruct import Reconstructor
    m = "stereo_coarse_guided_depth"
    rec = Reconstructor(cap, ReconParams(method=m, uv_size=64, stereo_frames="speckle"))
    front = rec.fronts(cap.neutral, None, ("markers", "stereo"))["stereo"]
    with_depths, valid = rec.estimate_normals(front, m)
    without, _ = NORMAL_METHODS["coarse_guided_depth"](front.images["center"], front.light_cam,
                                                       front.mask, front.coarse_normals_cam)
    assert np.abs(with_depths - without)[valid].max() > 1e-3


def test_a_depth_method_that_falls_back_shares_the_fallbacks_normals(speckle_sphere, monkeypatch):
    """On the ordinary frames' stereo, stereo_coarse_guided_depth and stereo_coarse_guided_
    reshade run one shading solve per front between them, not two."""
    from facedetail.acquisition import normal_methods
    from facedetail.acquisition.reconstruct import ReconParams, Reconstructor

    calls = []
    solve = normal_methods.NORMAL_METHODS["coarse_guided_reshade"]
    monkeypatch.setitem(normal_methods.NORMAL_METHODS, "coarse_guided_reshade",
                        lambda *a, **k: calls.append(1) or solve(*a, **k))
    methods = ["stereo_coarse_guided_reshade", "stereo_coarse_guided_depth"]
    rec = Reconstructor(speckle_sphere, ReconParams(method=methods[0], uv_size=64,
                                                    stereo_frames="plain"))
    results = list(rec.results([], methods))          # the neutral alone
    assert len(results) == 2 and len(calls) == 1
    np.testing.assert_array_equal(results[0][2].normals, results[1][2].normals)


def test_the_stereo_stage_starts_from_the_local_kernels_head(speckle_sphere, monkeypatch):
    """ReconParams.stereo_prior_rbf: the stereo stage refines the generic head deformed by the
    RBF with that kernel; "exp64" starts it from the markers' head itself; "rigid_gauss16" (the
    default) moves it from the neutral's markers on an expression and is "sim_gauss16" on the
    neutral; the markers' stage is the thesis's either way; an unknown kernel is one
    InputError."""
    from facedetail.acquisition.dense_coarse import DenseCoarse
    from facedetail.acquisition.reconstruct import ReconParams, Reconstructor
    from facedetail.synthesis.rbf import deform_mesh, deform_similar

    seen = []
    refine = DenseCoarse.refine
    monkeypatch.setattr(DenseCoarse, "refine",
                        lambda self, e, images, x, *rest: seen.append(np.array(x)) or
                        refine(self, e, images, x, *rest))
    fronts = {}
    for phi in ("gauss16", "exp64", "rigid_gauss16"):
        rec = Reconstructor(speckle_sphere, ReconParams(method="stereo_coarse_guided", uv_size=64,
                                                        stereo_prior_rbf=phi))
        fronts[phi] = rec.fronts(speckle_sphere.neutral, None, ("markers", "stereo"))
        sm = fronts[phi]["markers"].markers
        src, dst = rec.generic_markers[sm.found], sm.positions_mm[sm.found]
        expected = (deform_similar(rec.generic.vertices, src, dst) if phi == "rigid_gauss16"
                    else deform_mesh(rec.generic.vertices, src, dst, phi=phi))
        np.testing.assert_allclose(seen[-1], expected, atol=1e-9)
        np.testing.assert_allclose(fronts[phi]["markers"].coarse, rec.deformed_generic(sm),
                                   atol=1e-9)
    assert np.abs(seen[0] - seen[1]).max() > 1e-3            # the kernels differ on this head
    # on an expression, rigid_gauss16 moves the head from the neutral's markers (the prior,
    # where the neutral lacks one its coarse head's point, as Reconstructor.results has it)
    e = next(x for x in speckle_sphere.all_expressions if x != speckle_sphere.neutral)
    neutral_mm = np.where(sm.found[:, None], sm.positions_mm,
                          rec.deformed_generic(sm)[rec.marker_vertices]) + [0.0, 3.0, 0.0]
    f = rec.fronts(e, neutral_mm, ("markers", "stereo"))["markers"].markers.found
    exp_sm = rec.markers(e, rec.load_images(e), neutral_mm)
    np.testing.assert_allclose(
        seen[-1], deform_similar(rec.generic.vertices, rec.generic_markers[f],
                                 exp_sm.positions_mm[f], reference=neutral_mm[f]), atol=1e-9)
    assert ReconParams().stereo_prior_rbf == "rigid_gauss16"
    with pytest.raises(InputError, match="stereo_prior_rbf"):
        Reconstructor(speckle_sphere, ReconParams(method="stereo_coarse_guided",
                                                  stereo_prior_rbf="exp32"))
