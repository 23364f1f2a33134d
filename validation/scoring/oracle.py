"""The oracle reconstruction: what this pipeline reaches with perfect shape from shading.

``oracle_normals`` is the method's own front end with one output replaced by the truth: the
true center-view normals in place of the recovered ones. Everything else is the method's: the
markers, the RBF-deformed generic head, the skipped regions, the Beier–Neely alignment and the
NDM in the image (3.3), the UV mapping through the coarse head, the adaptive filter (3.4). It
is reconstructed as one more method beside the others (``OracleReconstructor`` runs in
facedetail's reconstruct workers through their reconstructor factory, so every expression's
front end is literally the one the methods share) and written as a RECON folder like theirs,
so every stage score (NDM, synthesis, retargeting, relighting) gets an oracle column, and
``detail captured`` = (E_none − E_method) / (E_none − E_oracle) says how much of the
achievable gain a method took.

What it holds fixed: the markers, the coarse head and its UV mapping, the alignment and the
filter. What it does not: the NDM's own errors from those (misplaced wrinkles, smoothing).
"""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path

import numpy as np

from facedetail.acquisition.reconstruct import ReconParams
from facedetail.acquisition.reconstruct_workers import reconstruct_methods
from facedetail.formats.recon_format import COMPLETE_FILE, Reconstruction, file_hash
from synthetic_capture.truth_format import read_truth
from validation.scoring.attribution import TruthReconstructor
from validation.scoring.comparison import ORACLE

#: The reconstructor factory facedetail's workers build (reconstruct.make_reconstructor).
FACTORY = "validation.scoring.oracle:OracleReconstructor"

DESCRIPTION = ("the true center-view normals in place of the recovered ones; the method's own "
               "markers, coarse head, skipped regions, Beier-Neely alignment, NDM, adaptive "
               "filter and UV mapping")


#: the same on the stereo coarse stage (methods.coarse_stage reads the prefix): the bound of
#: what a shading step can reach on the stereo head (benchmarks/ndm_bound.py)
STEREO_ORACLE = "stereo_" + ORACLE


class OracleReconstructor(TruthReconstructor):
    """The methods' Reconstructor that also knows the method ``oracle_normals`` (the truth's
    normals); the registered methods run unchanged beside it, on the same front end."""

    extra_methods = (ORACLE, STEREO_ORACLE)

    def __init__(self, capture, params: ReconParams):
        super().__init__(capture, params, read_truth(capture.root), None)

    def estimate_normals(self, front, method):
        if method in (ORACLE, STEREO_ORACLE):
            return self.true_normals(front)
        return super().estimate_normals(front, method)

    def extra_center_layers(self, res, method):
        """The oracle's center.exr also holds the front's coarse head in the center view
        (``coarse_normal`` world, ``coarse_valid``): the ``none`` column of the center-view
        scores, without rasterising the coarse head again."""
        if method != ORACLE or res.view is None:
            return {}
        return {"coarse_normal": res.view.normal.astype(np.float32),
                "coarse_valid": res.view.mask.astype(np.float32)}


def _params(like: Reconstruction) -> ReconParams:
    known = {f.name for f in fields(ReconParams)}
    return replace(ReconParams(**{k: v for k, v in like.doc["parameters"].items() if k in known}),
                   method=ORACLE)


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
    capture_hash = file_hash(capture.root / "capture.json")
    return (doc.get("method") == ORACLE and same
            and doc.get("dataset", {}).get("capture_hash") == capture_hash
            and doc.get("expression_order") == like.expressions)


def oracle_reconstruction(capture, like: Reconstruction, out: str | Path,
                          workers: int = 0) -> Reconstruction:
    """The ``oracle_normals`` RECON of ``capture`` in ``out`` with ``like``'s parameters (a
    reconstruction of the same capture; reused when ``out`` holds one for the same capture,
    parameters and expressions)."""
    out = Path(out)
    if not _reusable(out, capture, like):
        reconstruct_methods(capture.root, [_params(like)], [out], workers, reconstructor=FACTORY)
    return Reconstruction(out)
