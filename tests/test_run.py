"""`facedetail run` end to end on a small capture: every stage, the report, and regression."""

import json

import numpy as np
import pytest
from conftest import tiny_run_options as _opts

from validation.report.headline import headline_table
from validation.report.regression import assert_report_close
from validation.report.report_json import read_report_json
from validation.run import run


def test_every_stage_reports(tiny_run):
    out, res = tiny_run
    m = res["metrics"]
    assert (out / "report" / "report.html").is_file()
    doc = read_report_json(out / "report" / "report.json")
    assert doc["metrics"] == m
    for method in res["methods"]:
        for key in (f"normals.{method}.skin.angular_error_deg.median",
                    f"ndm_uv.{method}.skin.angular_error_deg.median",
                    f"synthesis_loo.{method}.skin.angular_error_deg.median",
                    f"relight.{method}.psnr_db"):
            assert key in m and np.isfinite(m[key]), key
    for key in ("attribution.thesis.full_deg", "attribution.thesis.markers.share",
                "attribution.thesis.coarse_geometry.with_truth_deg"):
        assert key in m and np.isfinite(m[key]), key
    assert "relight.none.psnr_db" in m and "ndm_uv.none.skin.angular_error_deg.median" in m
    for stage in ("capture", "score", "synthesis", "relight"):
        assert m[f"timings_s.{stage}"] >= 0
    meta = doc["metadata"]["relight"]         # the configured count, the capture's spp
    truth = json.loads((out / "dataset" / "truth" / "truth.json").read_text())
    assert len(meta["expressions"]) == 1 and len(meta["lights_mm"]) == 2
    assert meta["spp"] == truth["generator"]["rig"]["render"]["spp"]
    table = headline_table(m, res["methods"])
    assert "marker triangulation RMS" in table and res["methods"][0] in table


def test_the_coarse_head_distance_splits_at_the_chin(tiny_run):
    """Above and below the chin partition the face's vertices, the same set in every
    expression, so their count-weighted means give back the whole face's mean."""
    from validation.scoring.score import Scorer

    out, res = tiny_run
    m = res["metrics"]
    scorer = Scorer.open(out / "dataset")
    below = scorer.below_chin(scorer.face_vertices)
    assert 0 < below.sum() < len(below)
    for method in res["methods"]:
        key = f"geometry.{method}.coarse_to_true_mm"
        whole, up, down = (m[f"{key}{part}.mean"] for part in ("", ".above_chin", ".below_chin"))
        assert whole == pytest.approx(((~below).sum() * up + below.sum() * down) / len(below),
                                      rel=1e-9)
        assert up != down


def _copy_of_run(out, to, *folders):
    """A new run folder holding ``out``'s dataset and ``folders`` (the session's run stays as
    it is for the other tests)."""
    import shutil
    for f in ("dataset", *folders):
        shutil.copytree(out / f, to / f)
    return to


def test_rerun_reuses_the_capture_and_reproduces_the_report(tiny_run, tmp_path):
    out, res = tiny_run
    again = run(_copy_of_run(out, tmp_path), _opts(attribution=False))
    assert again["seconds"]["capture"] < 1.0, "a finished capture is reused"

    def timing_free(metrics):   # what both runs computed (the rerun has no attribution)
        return {k: v for k, v in metrics.items()
                if not k.startswith(("timings_s", "attribution", "detail_captured"))}
    assert_report_close({"metrics": timing_free(again["metrics"])},
                        {"metrics": timing_free(res["metrics"])}, {}, default_rel=1e-9)


def test_a_rerun_reads_the_truths_relit_renders_back_from_the_cache(tiny_run, tmp_path,
                                                                      monkeypatch):
    from validation.relighting.relight import RelightBench

    out, res = tiny_run
    kept = sorted((out / "cache" / "relight_truth").glob("*.exr"))
    assert len(kept) == 1, "one relit expression: one file of its truth's renders"

    def no_render(*a, **k):
        raise AssertionError("the truth was rendered again")
    monkeypatch.setattr(RelightBench, "_render_truth", no_render)
    again = run(_copy_of_run(out, tmp_path, "cache"), _opts(attribution=False))
    relit = {k: v for k, v in res["metrics"].items() if k.startswith("relight.")}
    assert relit and {k: again["metrics"][k] for k in relit} == relit   # every column, exactly
    # another light is another key: the cache is never read for renders it does not hold
    lights = [np.array([0.0, 0.0, 500.0])]
    assert _key(out, lights) == _key(out, [lights[0].copy()])
    assert _key(out, lights) != _key(out, [lights[0] + 1.0])


def _key(out, lights):
    from facedetail.formats.capture_format import read_capture
    from synthetic_capture.truth_format import read_truth
    from validation.relighting.relight import TARGET_MM, truth_render_key

    return truth_render_key(read_truth(out / "dataset"), read_capture(out / "dataset"),
                            "neutral", lights, TARGET_MM, 4)


def test_scores_are_like_for_like_over_the_methods_compared(tiny_run, tmp_path):
    """With fewer methods compared, the shared texels grow: the thesis alone is scored on its
    own mask, which differs from the one it shares with coarse_guided_cone."""
    out, res = tiny_run
    alone = run(_copy_of_run(out, tmp_path), _opts(methods=("thesis",), attribution=False))
    alone = alone["metrics"]
    key = "ndm_uv.{}.skin.angular_error_deg.count"
    assert alone[key.format("thesis")] > res["metrics"][key.format("thesis")]
    assert res["metrics"][key.format("thesis")] == res["metrics"][key.format("coarse_guided_cone")]


def test_attribution_reads_the_full_run_from_the_reconstruction(tiny_run):
    """The full run's figure, read from the stored reconstruction, is the one a rerun gives."""
    from facedetail.acquisition.reconstruct import ReconParams
    from facedetail.formats.capture_format import read_capture
    from facedetail.formats.mesh_io import read_ply
    from synthetic_capture.truth_format import read_truth
    from validation.scoring.attribution import TruthReconstructor, wrinkle_medians
    from validation.scoring.score import Scorer
    out, res = tiny_run
    cap, truth = read_capture(out / "dataset"), read_truth(out / "dataset")
    gm_uv = read_ply(out / "dataset" / cap.generic_head).uv[cap.markers.vertex_indices]
    rec = TruthReconstructor(cap, ReconParams(method="thesis"), truth, None)
    exprs = [e for e in cap.expressions if e != cap.neutral][:1]
    rerun = wrinkle_medians(rec, ["thesis"], Scorer(cap, truth), gm_uv, exprs)["thesis"]
    assert rerun > 1.0
    assert abs(res["metrics"]["attribution.thesis.full_deg"] - rerun) < 1e-9


def test_a_missing_dataset_is_one_clear_error(tmp_path):
    """The reconstruct stage names the missing dataset (a failing worker: test_reconstruct_workers)."""
    from facedetail.errors import FaceDetailError
    from validation.run import reconstruct_all
    with pytest.raises(FaceDetailError) as info:
        reconstruct_all(tmp_path / "missing", ["thesis", "coarse_guided_cone"], tmp_path,
                        workers=2)
    msg = str(info.value)
    assert "missing: dataset folder not found" in msg and "Traceback" not in msg
    assert not any(tmp_path.glob("recon_*"))


def test_run_refuses_to_reuse_a_capture_without_the_speckle_frames_it_was_asked_for(tiny_run):
    from facedetail.errors import InputError

    out, _ = tiny_run
    before = sorted(p.name for p in out.iterdir())
    with pytest.raises(InputError, match="no speckle frames"):
        run(out, _opts(overrides={"light": {"stereo_pattern": "speckle"}}))
    assert sorted(p.name for p in out.iterdir()) == before


_H = _W = 8
_REF = [np.full((_H, _W, 3), 0.5, np.float32)]


def _fake_bench(monkeypatch) -> list:
    """Put a RelightBench in place that renders nothing: each image is the head's tag (its
    vertices' first coordinate) plus the map's first value (0 without a map), so scores tell
    the columns apart; returns the list of (tag, map value) it is asked to draw."""
    import validation.relighting.relight as relight

    drawn = []

    class Bench:
        def __init__(self, *a, **k):
            pass

        def truth_images(self, e, lights):
            return _REF, np.ones((_H, _W), bool), None

        def head_normals(self, size):
            return None

        def recon_images(self, coarse, ndm, valid, lights):
            shift = 0.0 if ndm is None else round(float(ndm.flat[0]), 6)
            drawn.append((float(coarse[0, 0]), shift))
            return [_REF[0] + float(coarse[0, 0]) + shift], np.ones((_H, _W), bool)

    monkeypatch.setattr(relight, "RelightBench", Bench)
    return drawn


class _Recon:
    """A reconstruction whose coarse heads carry its tag (the neutral's one more) and whose
    NDM is 0.1 everywhere."""

    def __init__(self, tag):
        self.tag = tag

    def coarse_mesh(self, e):
        from types import SimpleNamespace

        return SimpleNamespace(vertices=np.full((3, 3), self.tag + (e == "neutral")))

    def layers(self, e, kind):
        return {"ndm": np.full((4, 4, 3), 0.1, np.float32), "ndm_valid": np.ones((4, 4), bool)}


def test_each_column_is_relit_on_its_own_coarse_head(monkeypatch):
    """A stereo method's NDM goes on its own (stereo) head, none on the first method's head,
    and none_stereo on the stereo head: the columns that compare details hold the head fixed."""
    from types import SimpleNamespace

    from validation.run import relight_all

    drawn = _fake_bench(monkeypatch)
    recons = {"thesis": _Recon(0.01), "stereo_coarse_guided": _Recon(0.02),
              "oracle_normals": _Recon(0.01)}
    scorer = SimpleNamespace(_wrinkle_pixels=lambda e, tv: np.zeros((_H, _W), bool))
    scores, _, composed = relight_all(None, None, None, recons, scorer, ["smile"], [None], 4)
    assert composed == {}
    assert sorted(drawn) == sorted([(0.01, 0.0), (0.02, 0.0), (0.01, 0.1), (0.02, 0.1),
                                    (0.01, 0.1)])
    assert set(scores) == {"none", "none_stereo", *recons}
    psnr = {m: s["psnr_db"] for m, s in scores.items()}
    assert psnr["none"] > psnr["none_stereo"] > psnr["stereo_coarse_guided"]   # 0.01, 0.02, 0.12
    assert psnr["thesis"] == psnr["oracle_normals"] > psnr["stereo_coarse_guided"]


def test_a_composition_is_relit_on_each_methods_own_head_with_its_own_map(monkeypatch):
    """relight_all's compositions: each method's head again, with the map detail_maps makes
    from that method's layers, its head and its neutral's head; scored like for like beside the
    thesis's columns, which stay as they were."""
    from types import SimpleNamespace

    import validation.run as run_mod

    drawn = _fake_bench(monkeypatch)
    seen = []

    def maps(c, uv, head, neutral_head, raster):
        seen.append((c, float(head[0, 0]), float(neutral_head[0, 0])))
        return np.full((4, 4, 3), 0.3, np.float32)

    monkeypatch.setattr(run_mod, "detail_maps", maps)
    recons = {"thesis": _Recon(0.01), "stereo_coarse_guided": _Recon(0.02)}
    wrinkles = np.zeros((_H, _W), bool)
    wrinkles[2:4, 2:4] = True
    scorer = SimpleNamespace(_wrinkle_pixels=lambda e, tv: wrinkles)
    capture = SimpleNamespace(neutral="neutral")
    scores, crops, composed = run_mod.relight_all(capture, None, None, recons, scorer, ["smile"],
                                                  [None], 4, compositions=["departure"])
    # the pictured crops: every column scored, the compositions' beside the thesis's
    (row,) = crops.values()
    assert list(row) == ["truth", "none", "none_stereo", "thesis", "stereo_coarse_guided",
                         "thesis (departure)", "stereo_coarse_guided (departure)"]
    assert sorted(seen) == [("departure", 0.01, 1.01), ("departure", 0.02, 1.02)]
    assert sorted(drawn) == sorted([(0.01, 0.0), (0.02, 0.0), (0.01, 0.1), (0.02, 0.1),
                                    (0.01, 0.3), (0.02, 0.3)])
    assert set(scores) == {"none", "none_stereo", *recons}
    assert set(composed) == {"departure"} and set(composed["departure"]) == set(recons)
    psnr = {m: s["psnr_db"] for m, s in composed["departure"].items()}
    assert psnr["thesis"] > psnr["stereo_coarse_guided"] < scores["stereo_coarse_guided"]["psnr_db"]


def test_the_headline_shows_none_stereo_where_the_run_scored_it():
    from validation.report.headline import headline_block

    m = {"relight.none.psnr_db": 25.0, "relight.none_stereo.psnr_db": 28.0,
         "relight.coarse_guided.psnr_db": 25.5, "relight.stereo_coarse_guided.psnr_db": 26.5,
         "relight.oracle_normals.psnr_db": 27.0}
    block = headline_block(m, ["coarse_guided", "stereo_coarse_guided"])
    assert block["columns"] == ["coarse_guided", "stereo_coarse_guided", "none", "none_stereo",
                                "oracle"]
    stereo, markers = block["sentences"][1], block["sentences"][0]
    assert "+1.50 dB against no detail" in stereo and "-1.50 dB against none_stereo" in stereo
    assert "none_stereo" not in markers             # its own head is none's
    assert "none_stereo" in headline_table(m, ["coarse_guided", "stereo_coarse_guided"])
    del m["relight.none_stereo.psnr_db"]
    assert headline_block(m, ["coarse_guided"])["columns"] == ["coarse_guided", "none", "oracle"]


def test_the_headline_shows_each_composition_beside_the_thesis_against_the_head_alone():
    from validation.report.headline import headline_block, headline_table

    m = {"relight.none.psnr_db": 25.0, "relight.none_stereo.psnr_db": 28.0,
         "relight.none.wrinkle.psnr_db": 22.0, "relight.none_stereo.wrinkle.psnr_db": 24.0,
         "relight.stereo_coarse_guided.psnr_db": 26.5,
         "relight.stereo_coarse_guided.wrinkle.psnr_db": 27.0,
         "composition.departure.relight.stereo_coarse_guided.psnr_db": 27.5,
         "composition.departure.relight.stereo_coarse_guided.wrinkle.psnr_db": 27.25,
         "composition.departure.relight.oracle_normals.psnr_db": 29.0}
    block = headline_block(m, ["stereo_coarse_guided"])
    row = next(r for r in block["rows"] if r["label"] == "whole-result relit PSNR, skin (departure)")
    # the heads alone are the same under every composition: none's own figures, like for like
    assert row["values"] == {"stereo_coarse_guided": 27.5, "none": 25.0, "none_stereo": 28.0,
                             "oracle": 29.0}
    labels = [r["label"] for r in block["rows"]]
    assert labels.index("whole-result relit PSNR, wrinkles (departure)") == \
        labels.index("whole-result relit PSNR, wrinkles") + 2
    assert "with the departure composition, all skin -0.50 dB, the wrinkles +3.25 dB against " \
           "none_stereo" in block["sentences"][0]
    assert "whole-result relit PSNR, skin (departure)" in headline_table(m, ["stereo_coarse_guided"])
    assert any(n.startswith("Compositions (departure) — ") for n in block["notes"])
    assert not any(n.startswith("Compositions") for n in headline_block(
        {"relight.none.psnr_db": 25.0}, ["thesis"])["notes"])


def test_a_detail_map_that_adds_nothing_relights_like_the_head_alone(tiny_run):
    """RelightBench: a coarse head with an all-zero NDM renders as the head without a normal
    map. The map is encoded in the frame of the normals the renderer shades with (area-weighted,
    as detailed_normals_uv adds the map to); encoded in the angle-weighted frame that a PLY
    without normals would get, every texel tilts by the two normals' difference (on the
    default preset's stereo head that cost 1.6 dB on all skin)."""
    from facedetail.formats.capture_format import read_capture
    from facedetail.formats.recon_format import Reconstruction
    from synthetic_capture.truth_format import read_truth
    from validation.relighting.relight import RelightBench, unseen_lights
    from validation.scoring.comparison import common_valid
    from validation.scoring.metrics_images import psnr

    out, _ = tiny_run
    capture, truth = read_capture(out / "dataset"), read_truth(out / "dataset")
    recon = Reconstruction(out / "recon_thesis")
    from validation.scoring.score import Scorer

    generic = Scorer.open(out / "dataset").generic
    bench = RelightBench(capture, truth, generic, spp=4)
    e = recon.expressions[1]
    head, uv = recon.coarse_mesh(e).vertices, recon.layers(e, "uv")
    lights = unseen_lights(capture, 1)
    (bare,), cov0 = bench.recon_images(head, None, None, lights)
    zero = np.zeros_like(uv["ndm"])
    (flat,), cov1 = bench.recon_images(head, zero, uv["ndm_valid"], lights)
    both = common_valid([cov0, cov1], cov0)
    peak = float(np.percentile(bare[both], 99.5))
    # the same bits up to the renderer's float noise (166 dB here; 52 dB with the old frame)
    assert psnr(flat, bare, both, data_range=peak) > 80.0


def test_a_compositions_relighting_captured_share_is_against_the_head_alone_and_its_oracle():
    from validation.report.headline import detail_captured_all

    nested = {"relight": {"none": {"wrinkle": {"nmse": 0.010}},
                          "coarse_guided": {"wrinkle": {"nmse": 0.008}},
                          "oracle_normals": {"wrinkle": {"nmse": 0.006}}},
              "composition": {"departure": {"relight": {
                  "coarse_guided": {"wrinkle": {"nmse": 0.007}},
                  "oracle_normals": {"wrinkle": {"nmse": 0.004}}}}}}
    got = detail_captured_all(nested, ["coarse_guided"])["coarse_guided"]
    assert got["relight.wrinkle"] == pytest.approx(0.5)                   # (10 - 8) / (10 - 6)
    assert got["composition.departure.relight.wrinkle"] == pytest.approx(0.5)  # (10 - 7) / (10 - 4)


def test_a_compositions_synthesis_scores_its_detailed_normals_alone_and_reads_no_true_mesh(
        tiny_run, monkeypatch):
    """detailed_only (a composition's maps are not NDMs) gives the same detailed-normal scores
    as the full scoring, on the same texels, without the NDM, marker, geometry and texture
    scores and without reading or indexing any true mesh."""
    from facedetail.formats.mesh_io import read_ply
    from facedetail.formats.recon_format import Reconstruction
    from facedetail.synthesis.synthesizer import PrototypeSet
    from validation.run import _targets
    from validation.scoring.comparison import ORACLE
    from validation.scoring.score import Scorer, score_synthesis_methods

    out, res = tiny_run
    scorer = Scorer.open(out / "dataset")
    cap = scorer.capture
    generic = read_ply(out / "dataset" / cap.generic_head)
    mv = cap.markers.vertex_indices
    jobs = {}
    for m in [*res["methods"], ORACLE]:       # the run's columns
        recon = Reconstruction(out / f"recon_{m}")
        protos = PrototypeSet.from_reconstruction(recon, generic, mv, composition="departure")
        jobs[m] = (recon, protos, _targets(recon, cap.held_out, mv))
    assert cap.held_out
    full = score_synthesis_methods(scorer, jobs, scorer.face_vertices, keep_maps=0)

    def no_mesh(*a, **k):
        raise AssertionError("a true mesh was read")
    monkeypatch.setattr(Scorer, "build_surface", no_mesh)
    alone = score_synthesis_methods(scorer, jobs, scorer.face_vertices, keep_maps=0,
                                    detailed_only=True)
    assert set(alone) == set(full)
    for m, sc in alone.items():
        assert sc.metrics["detailed"] == full[m].metrics["detailed"]
        assert not {"wrinkle", "skin", "geometry_mm", "markers_mm", "texture_psnr_db"} \
            & set(sc.metrics), m
    composed = res["metrics"]    # the run's composition rows are these scores
    key = "composition.departure.synthesis_held_out.{}.detailed.skin.angular_error_deg.median"
    for m in res["methods"]:
        assert composed[key.format(m)] == pytest.approx(
            alone[m].metrics["detailed"]["skin"]["angular_error_deg"]["median"], rel=1e-12)
