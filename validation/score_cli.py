"""``facedetail score DATASET RECON --out REPORT``: one reconstruction against the truth."""

from __future__ import annotations

from pathlib import Path

from facedetail.formats.recon_format import Reconstruction, check_recon_matches, file_hash
from validation.relighting.relight import TARGET_MM as RELIGHT_TARGET_MM
from validation.relighting.relight import unseen_lights
from validation.report.headline import detail_captured_all, headline_block, headline_table
from validation.report.report_html import write_report_html
from validation.report.report_json import flatten, report_metadata, write_report_json
from validation.run import BETTER, _heatmaps, synthesis_all
from validation.scoring.center_view import DetailLights, center_view_scores
from validation.scoring.comparison import NONE, ORACLE
from validation.scoring.oracle import oracle_reconstruction
from validation.scoring.score import Scorer


def score_reconstruction(dataset: str | Path, recon_dir: str | Path, out: str | Path) -> dict:
    check_recon_matches(recon_dir, dataset)
    scorer = Scorer.open(dataset)
    capture, truth, generic = scorer.capture, scorer.truth, scorer.generic
    recon = Reconstruction(recon_dir)
    m = recon.doc["method"]
    face_idx, gm_uv = scorer.face_vertices, scorer.generic_uv_markers
    out = Path(out)
    # the oracle beside the method: its front end with the true normals (validation.scoring.oracle)
    scored = {m: recon, ORACLE: oracle_reconstruction(capture, recon, out / ORACLE)}
    lights = DetailLights(unseen_lights(capture), RELIGHT_TARGET_MM, capture.light.intensity,
                          capture.ambient)
    nested = {"markers": scorer.markers(recon), "geometry": scorer.geometry(recon, face_idx)}
    nested.update(center_view_scores(scorer, scored, lights, coarse_from=recon,
                                     image_from=recon))
    nested["ndm_uv"], heat = scorer.ndm_uv_methods(scored, gm_uv, keep_maps=4)
    nested.update(synthesis_all(scorer, capture, generic, scored, face_idx))
    nested["detail_captured"] = detail_captured_all(nested, [m])
    metrics = flatten(nested)
    meta = report_metadata(dataset_hash=file_hash(Path(dataset) / "capture.json"),
                           seed=truth.seed, extra={"reconstruction": str(recon_dir), "method": m})
    write_report_json(out / "report.json", metrics, meta)
    write_report_html(out / "report.html", {"title": f"facedetail score — {m}", "metrics": metrics,
                                            "methods": [m, NONE, ORACLE], "metadata": meta,
                                            "better": BETTER,
                                            "headline": headline_block(metrics, [m]),
                                            "heatmaps": _heatmaps(heat)})
    print(headline_table(metrics, [m]))
    print(f"report: {out / 'report.html'}")
    return metrics

