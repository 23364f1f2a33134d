"""`facedetail run` end to end on a small capture: every stage, the report, and regression."""

import numpy as np
import pytest

from validation.regression import assert_report_close
from validation.report_json import read_report_json
from validation.run import RunOptions, headline_table, run


def _opts(**kw):
    """The tiny preset of the procedural head, every stage, kept small."""
    kw.setdefault("methods", ("thesis", "coarse_guided_cone"))
    return RunOptions(preset="tiny", relight_expressions=1, relight_lights=2,
                      attribution_expressions=1, attribution_methods=("thesis",), **kw)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    return out, run(out, _opts())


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
    table = headline_table(m, res["methods"])
    assert "marker triangulation RMS" in table and res["methods"][0] in table


def test_rerun_reuses_the_capture_and_reproduces_the_report(tiny_run, tmp_path):
    out, res = tiny_run
    again = run(out, _opts(methods=("thesis",), attribution=False))
    assert again["seconds"]["capture"] < 1.0, "a finished capture is reused"

    def thesis_part(metrics):  # what both runs computed: the thesis's scores and the shared ones
        return {k: v for k, v in metrics.items()
                if not k.startswith(("timings_s", "attribution")) and "coarse_guided" not in k}
    timing_free, reference = thesis_part(again["metrics"]), thesis_part(res["metrics"])
    assert_report_close({"metrics": timing_free}, {"metrics": reference}, {}, default_rel=1e-9)


def test_attribution_reads_the_full_run_from_the_reconstruction(tiny_run):
    """The full run's figure, read from the stored reconstruction, is the one a rerun gives."""
    from facedetail.capture_format import read_capture
    from facedetail.mesh_io import read_ply
    from facedetail.reconstruct import ReconParams
    from synthetic_capture.truth_format import read_truth
    from validation.attribution import TruthReconstructor, wrinkle_medians
    from validation.score import Scorer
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
