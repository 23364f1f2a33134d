"""``facedetail score DATASET RECON --out REPORT``: one reconstruction against the truth."""

from __future__ import annotations

from pathlib import Path

from facedetail.capture_format import read_capture
from facedetail.mesh_io import read_ply
from facedetail.recon_format import Reconstruction, check_recon_matches, file_hash
from facedetail.synthesis import PrototypeSet
from synthetic_capture.truth_format import read_truth

from .report_html import write_report_html
from .report_json import flatten, report_metadata, write_report_json
from .run import BETTER, _heatmaps, _targets, headline_table
from .score import Scorer, face_vertices, score_synthesis


def score_reconstruction(dataset: str | Path, recon_dir: str | Path, out: str | Path) -> dict:
    check_recon_matches(recon_dir, dataset)
    capture = read_capture(dataset)
    truth = read_truth(dataset)
    recon = Reconstruction(recon_dir)
    m = recon.doc["method"]
    generic = read_ply(Path(dataset) / capture.generic_head)
    mv = capture.markers.vertex_indices
    scorer = Scorer(capture, truth)
    face_idx = face_vertices(generic, scorer.labels_uv,
                             truth.doc.get("region_codes", {"skin": 1}))
    gm_uv = generic.uv[mv]
    nested = {"markers": scorer.markers(recon), "geometry": scorer.geometry(recon, face_idx),
              "normals": {m: scorer.normals(recon)}, "ndm_uv": {}}
    nested["ndm_uv"][m], maps = scorer.ndm_uv(recon, gm_uv)
    nested["ndm_uv"]["none"], _ = scorer.ndm_uv(recon, gm_uv, zero=True)
    protos = PrototypeSet.from_reconstruction(recon, generic, mv)
    held = _targets(recon, [e for e in capture.held_out if e in recon.expressions], mv)
    if held:
        nested["synthesis_held_out"] = {m: score_synthesis(scorer, recon, protos, held,
                                                           face_idx).metrics}
    loo = _targets(recon, [e for e in protos.names if e != capture.neutral], mv)
    nested["synthesis_loo"] = {m: score_synthesis(scorer, recon, protos, loo, face_idx).metrics}
    metrics = flatten(nested)
    meta = report_metadata(dataset_hash=file_hash(Path(dataset) / "capture.json"),
                           seed=truth.seed, extra={"reconstruction": str(recon_dir), "method": m})
    out = Path(out)
    write_report_json(out / "report.json", metrics, meta)
    write_report_html(out / "report.html", {"title": f"facedetail score — {m}", "metrics": metrics,
                                            "methods": [m, "none"], "metadata": meta,
                                            "better": BETTER, "heatmaps": _heatmaps({m: maps})})
    print(headline_table(metrics, [m]))
    print(f"report: {out / 'report.html'}")
    return metrics
