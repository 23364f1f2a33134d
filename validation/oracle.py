"""The oracle reconstruction: what this pipeline reaches with perfect shape from shading.

``oracle_normals`` is the method's own front end with one output replaced by the truth: the
true center-view normals in place of the recovered ones. Everything else is the method's: the
markers (read from a reconstruction of the same capture, so they are the very ones the methods
used), the RBF-deformed generic head, the skipped regions, the Beier–Neely alignment and the
NDM in the image (3.3), the UV mapping through the coarse head, the adaptive filter (3.4). It
is written as a RECON folder like any method's, so every stage score (NDM, synthesis,
retargeting, relighting) gets an oracle column, and ``detail captured`` =
(E_none − E_method) / (E_none − E_oracle) says how much of the achievable gain a method took.

What it holds fixed: the markers, the coarse head and its UV mapping, the alignment and the
filter. What it does not: the NDM's own errors from those (misplaced wrinkles, smoothing).
"""

from __future__ import annotations

import time
from dataclasses import fields
from pathlib import Path

import numpy as np

from facedetail.marker_tracking import StereoMarkers
from facedetail.progress import progress
from facedetail.recon_format import (COMPLETE_FILE, Reconstruction, file_hash, staged_folder,
                                     write_reconstruction_json)
from facedetail.reconstruct import ReconParams, recon_doc, reconstruct_into

from .attribution import TruthReconstructor
from .comparison import ORACLE

DESCRIPTION = ("the true center-view normals in place of the recovered ones; the method's own "
               "markers, coarse head, skipped regions, Beier-Neely alignment, NDM, adaptive "
               "filter and UV mapping")


class OracleNormals(TruthReconstructor):
    """TruthReconstructor with the ``normals`` stage, whose markers are those already
    triangulated in ``like`` (a reconstruction of the same capture): only the center image is
    read (its texture goes into UV space as the method's does)."""

    def __init__(self, capture, params: ReconParams, truth, like: Reconstruction):
        super().__init__(capture, params, truth, "normals")
        self.like = like

    def load_images(self, expression):
        img = self.capture.load_image(expression, "center", self.params.image_kind)
        return {"center": img}

    def markers(self, expression, images, prior):
        pos, found = self.like.markers(expression)
        entry = self.like.doc["expressions"][expression]["markers"]
        ids = self.like.marker_ids
        resid = np.array([entry["reprojection_px"].get(m, 0.0) for m in ids])
        return StereoMarkers(pos, found, tuple(entry["status"][m] for m in ids),
                             np.zeros((2, len(ids), 2)), resid)


def _params(like: Reconstruction) -> ReconParams:
    known = {f.name for f in fields(ReconParams)}
    return ReconParams(**{k: v for k, v in like.doc["parameters"].items() if k in known})


def _reusable(out: Path, capture, like: Reconstruction) -> bool:
    """An oracle already in ``out`` for this capture, these parameters and expressions."""
    if not (out / COMPLETE_FILE).is_file():
        return False
    try:
        doc = Reconstruction(out).doc
    except Exception:          # any unreadable folder is rebuilt, never trusted
        return False
    same = {k: v for k, v in doc.get("parameters", {}).items() if k != "method"} == \
        {k: v for k, v in like.doc["parameters"].items() if k != "method"}
    return (doc.get("method") == ORACLE and same
            and doc.get("dataset", {}).get("capture_hash") == file_hash(capture.root / "capture.json")
            and doc.get("expression_order") == like.expressions)


def oracle_reconstruction(capture, truth, like: Reconstruction, out: str | Path) -> Reconstruction:
    """The ``oracle_normals`` RECON of ``capture`` in ``out`` (reused when one for the same
    capture, parameters and expressions is there), with ``like``'s markers and parameters."""
    out = Path(out)
    if _reusable(out, capture, like):
        return Reconstruction(out)
    params = _params(like)
    rec = OracleNormals(capture, params, truth, like)
    t0 = time.perf_counter()
    with staged_folder(out) as stage:
        with progress(desc=f"reconstruct [{ORACLE}]", total=len(like.expressions),
                      unit="expr") as bar:
            entries, = reconstruct_into(capture, [params], [stage],
                                        expressions=like.expressions, reconstructor=rec,
                                        on_expression=lambda *_: bar.update(1),
                                        show_progress=False)
        doc = recon_doc(capture, params, entries, time.perf_counter() - t0)
        doc["method"] = ORACLE
        doc["parameters"]["method"] = ORACLE
        doc["oracle"] = DESCRIPTION
        write_reconstruction_json(stage, doc)
    return Reconstruction(out)
