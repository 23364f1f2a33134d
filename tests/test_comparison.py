"""Like for like: methods scored on the pixels all of them cover, with none and the oracle."""

import shutil

import numpy as np
import pytest

from facedetail.formats.capture_format import read_capture
from facedetail.formats.exr import read_exr, write_exr
from facedetail.formats.mesh_io import read_ply
from facedetail.formats.recon_format import Reconstruction
from synthetic_capture.truth_format import read_truth
from validation.scoring.center_view import center_view_scores
from validation.scoring.comparison import (
    NONE,
    ORACLE,
    common_valid,
    coverage,
    detail_captured,
    share,
)
from validation.scoring.metrics_images import PSNR_CAP_DB
from validation.scoring.metrics_normals import angular_error_deg
from validation.scoring.score import Scorer


def test_detail_captured_is_the_share_of_the_achievable_gain():
    assert detail_captured(10.0, 7.0, 4.0) == pytest.approx(0.5)
    assert detail_captured(10.0, 4.0, 4.0) == pytest.approx(1.0)
    assert detail_captured(10.0, 12.0, 4.0) == pytest.approx(-1 / 3)     # detail that hurts
    assert detail_captured(10.0, 7.0, 10.0) is None       # nothing achievable: no share
    assert detail_captured(10.0, 7.0, 12.0) is None
    assert detail_captured(None, 7.0, 4.0) is None


def test_common_valid_and_coverage():
    a = np.zeros((4, 4), bool)
    a[:, :3] = True
    b = np.zeros((4, 4), bool)
    b[1:, :] = True
    within = np.ones((4, 4), bool)
    within[0, 0] = False
    c = common_valid([a, b], within)
    assert c.sum() == 9 and not c[0].any()
    assert coverage(a, within) == (11, 15)
    assert share([(11, 15), (4, 5)]) == pytest.approx(15 / 20)


@pytest.fixture(scope="module")
def twins(tiny_run, tmp_path_factory):
    """Two copies of one reconstruction: ``a`` as it is, ``b`` with the left half of every
    valid mask dropped (the same NDMs and normals, less coverage)."""
    out, _ = tiny_run
    src = out / "recon_coarse_guided_cone"
    root = tmp_path_factory.mktemp("twins")
    shutil.copytree(src, root / "a")
    shutil.copytree(src, root / "b")
    for f in list((root / "b").glob("*/*.exr")):
        layers = read_exr(f)
        for k in [k for k in layers if k.endswith("valid")]:
            v = layers[k].copy()
            v[:, : v.shape[1] // 2] = 0.0
            layers[k] = v
        write_exr(f, layers)
    cap, truth = read_capture(out / "dataset"), read_truth(out / "dataset")
    gm_uv = read_ply(out / "dataset" / cap.generic_head).uv[cap.markers.vertex_indices]
    return Scorer(cap, truth), gm_uv, Reconstruction(root / "a"), Reconstruction(root / "b")


def _without_coverage(d):
    if isinstance(d, dict):
        return {k: _without_coverage(v) for k, v in d.items() if k != "coverage"}
    return d


def test_same_ndm_different_masks_give_identical_scores_and_different_coverage(twins):
    scorer, gm_uv, a, b = twins
    pair, _ = scorer.ndm_uv_methods({"a": a, "b": b}, gm_uv)
    assert _without_coverage(pair["a"]) == _without_coverage(pair["b"])
    assert pair["b"]["coverage"] < 0.7 * pair["a"]["coverage"]
    alone, _ = scorer.ndm_uv_methods({"a": a}, gm_uv)   # on its own mask: another figure
    assert alone["a"]["skin"]["angular_error_deg"]["count"] > \
        pair["a"]["skin"]["angular_error_deg"]["count"]
    # none is scored on the same texels as the methods
    assert pair[NONE]["skin"]["angular_error_deg"]["count"] == \
        pair["a"]["skin"]["angular_error_deg"]["count"]

    normals = scorer.normals_methods({"a": a, "b": b})
    assert _without_coverage(normals["a"]) == _without_coverage(normals["b"])
    assert normals["b"]["coverage"] < normals["a"]["coverage"]

    image = center_view_scores(scorer, {"a": a, "b": b}, image_from=a)["ndm_image"]
    assert _without_coverage(image["a"]) == _without_coverage(image["b"])
    assert image["b"]["coverage"] < image["a"]["coverage"]


def test_the_oracle_is_the_truth_through_the_methods_front_end(tiny_run):
    out, res = tiny_run
    m = res["metrics"]
    oracle = Reconstruction(out / f"recon_{ORACLE}")
    first = Reconstruction(out / "recon_thesis")
    truth = read_truth(out / "dataset")
    assert oracle.doc["method"] == ORACLE and oracle.expressions == first.expressions
    for e in oracle.expressions[:2]:
        p0, f0 = first.markers(e)
        p1, f1 = oracle.markers(e)
        assert (f0 == f1).all() and np.allclose(p0[f0], p1[f1])          # the methods' markers
        assert np.allclose(first.coarse_mesh(e).vertices, oracle.coarse_mesh(e).vertices)
        lay, tv = oracle.layers(e, "center"), truth.view(e, "center")
        v = lay["valid"]
        assert v.sum() > 1000
        assert angular_error_deg(lay["normal"][v], tv.normal[v]).max() < 0.01
    # perfect normals through this pipeline beat no detail on the wrinkles, every stage
    for key in ("ndm_uv.{}.wrinkle.angular_error_deg.median",
                "ndm_image.{}.wrinkle.angular_error_deg.median",
                "synthesis_held_out.{}.wrinkle.angular_error_deg.median",
                "relight_detail.{}.wrinkle.nmse"):
        assert m[key.format(ORACLE)] < m[key.format(NONE)], key
    assert m[f"relight_detail.{ORACLE}.wrinkle.psnr_db"] == PSNR_CAP_DB   # it is the reference


def test_every_comparison_has_none_and_the_oracle(tiny_run):
    _, res = tiny_run
    m = res["metrics"]
    for col in (*res["methods"], NONE, ORACLE):
        for key in ("normals.{}.skin.angular_error_deg.median",
                    "ndm_uv.{}.wrinkle.angular_error_deg.median",
                    "ndm_image.{}.skin.angular_error_deg.median",
                    "relight_detail.{}.skin.psnr_db", "relight.{}.psnr_db",
                    "relight.{}.wrinkle.psnr_db", "synthesis_held_out.{}.skin.angular_error_deg.median"):
            assert np.isfinite(m[key.format(col)]), key.format(col)
    for method in res["methods"]:
        assert 0 < m[f"ndm_uv.{method}.coverage"] <= 1
        assert f"detail_captured.{method}.ndm_uv.wrinkle" in m
    # the default composition beside the thesis's: relit and synthesised, each method and the
    # oracle; the synthesised heads alone (none) are scored once, as the thesis's rows' none
    for col in (*res["methods"], ORACLE):
        for key in ("composition.departure.relight.{}.psnr_db",
                    "composition.departure.relight.{}.wrinkle.psnr_db",
                    "composition.departure.synthesis_held_out.{}.detailed.skin.angular_error_deg"
                    ".median", "synthesis_held_out.{}.detailed.skin.angular_error_deg.median"):
            assert np.isfinite(m[key.format(col)]), key.format(col)
    assert np.isfinite(m[f"synthesis_held_out.{NONE}.detailed.skin.angular_error_deg.median"])
    assert 0 < m[f"ndm_uv.{NONE}.compared_share"] <= 1
    # the thesis's alignment and no alignment, on the pixels whose surface moved
    assert m["alignment.none.moving.px.median"] > 0.5
    assert np.isfinite(m["alignment.marker_beier_neely.moving.px.median"])


def test_center_view_none_is_the_coarse_head(tiny_run):
    """``none`` in the center view is the coarse head's own normals: its error is that of the
    deformed generic head, which a hand computation reproduces on one expression."""
    from facedetail.geometry.surface_maps import view_maps

    out, _ = tiny_run
    cap, truth = read_capture(out / "dataset"), read_truth(out / "dataset")
    scorer = Scorer(cap, truth)
    r = Reconstruction(out / "recon_thesis")
    e = r.expressions[1]

    class One:                      # the reconstruction restricted to one expression
        doc, expressions = r.doc, [e]
        layers, coarse_mesh = r.layers, r.coarse_mesh

    normals = center_view_scores(scorer, {"thesis": One()}, None, coarse_from=One())["normals"]
    tv = truth.view(e, "center")
    c = r.coarse_mesh(e)
    vm = view_maps(c.vertices, c.faces, c.uv, cap.cameras["center"])
    skin = tv.mask & (tv.labels == scorer.codes["skin"]) & vm.mask & r.layers(e, "center")["valid"]
    want = np.median(angular_error_deg(vm.normal[skin], tv.normal[skin]))
    assert normals[NONE]["skin"]["angular_error_deg"]["median"] == pytest.approx(want, rel=1e-9)
    # the run takes the same coarse view from the oracle's center.exr instead of rasterising
    # its PLY again: the same pixels, the same normals (the PLY stores float32 vertices)
    lay = Reconstruction(out / f"recon_{ORACLE}").layers(e, "center")
    assert (lay["coarse_valid"] == vm.mask).mean() > 0.999
    both = lay["coarse_valid"] & vm.mask
    assert angular_error_deg(lay["coarse_normal"][both], vm.normal[both]).max() < 0.05


def test_true_correspondence_recovers_a_known_sub_pixel_shift():
    """A smooth UV field seen again shifted by (2.3, -1.7) px: every pixel's correspondence is
    found to a hundredth of a pixel, and a pixel whose point left the image is not."""
    from validation.scoring.image_ndm import true_correspondence

    H, W = 64, 80
    yy, xx = np.mgrid[:H, :W].astype(np.float64)

    def uv(x, y):
        return np.stack([0.2 + 0.004 * x + 2e-5 * x * y, 0.3 + 0.005 * y + 1e-5 * x ** 2], -1)

    src = uv(xx, yy)
    where = np.zeros((H, W), bool)
    where[10:50, 10:60] = True
    for shift in (np.array([2.3, -1.7]), np.array([0.3, -0.2])):   # searched / found in place
        dst = uv(xx - shift[0], yy - shift[1])      # the point of src pixel p is at p + shift
        xy, ok = true_correspondence(src, where, dst, np.ones((H, W), bool))
        assert ok.all()
        want = np.column_stack([xx[where], yy[where]]) + shift
        assert np.abs(xy - want).max() < 0.01
    where2 = np.zeros((H, W), bool)
    where2[5, 78] = True                             # its point lands outside the image
    dst = uv(xx - 2.3, yy + 1.7)
    _, ok2 = true_correspondence(src, where2, dst, np.ones((H, W), bool))
    assert not ok2.any()


def test_a_synthesised_head_alone_scores_as_a_hand_computation_of_its_normals(tiny_run):
    """synthesis_held_out.none.detailed: each held-out expression synthesised by every column,
    the first one's RBF head's own normals in UV against the true detailed normals, on the texels
    every column's synthesis covers, pooled over the held-out expressions."""
    from facedetail.formats.mesh_io import vertex_normals
    from facedetail.geometry.surface_maps import uv_attribute, uv_texel_grid
    from facedetail.synthesis.synthesizer import PrototypeSet, Synthesizer

    out, res = tiny_run
    cap = read_capture(out / "dataset")
    scorer = Scorer(cap, read_truth(out / "dataset"))
    generic, mv = scorer.generic, cap.markers.vertex_indices
    cols = [*res["methods"], ORACLE]
    recons = {c: Reconstruction(out / f"recon_{c}") for c in cols}
    protos = {c: PrototypeSet.from_reconstruction(r, generic, mv) for c, r in recons.items()}
    errs = []
    for e in cap.held_out:
        made = {}
        for c, r in recons.items():
            pos, found = r.markers(e)
            target = np.where(found[:, None], pos, r.coarse_mesh(e).vertices[mv])
            made[c] = Synthesizer(protos[c]).synthesize(target)
        first = made[cols[0]]
        T = first.ndm_uv.shape[0]
        ut = scorer.uv_truth(T, generic.uv[mv])
        grid = uv_texel_grid(generic.uv, generic.faces, T)
        n, nmask = uv_attribute(vertex_normals(first.vertices, generic.faces), generic.faces, grid)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        keep = nmask & ut.mask & np.logical_and.reduce([s.valid_uv for s in made.values()])
        cos = np.clip(np.sum(n[keep] * ut.normal[e][keep], axis=-1), -1, 1)
        errs.append(np.degrees(np.arccos(cos)))
    want = float(np.median(np.concatenate(errs)))
    got = res["metrics"][f"synthesis_held_out.{NONE}.detailed.skin.angular_error_deg.median"]
    assert got == pytest.approx(want, abs=1e-3)
