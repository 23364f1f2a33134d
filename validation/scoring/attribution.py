"""Error attribution: rerun the method with the truth in place of one stage's input at a time.

Stages (each replaced on its own, everything else as the method does it):

- ``markers``: the true 3D marker positions instead of the triangulated ones;
- ``light``: the true light. In a synthetic capture the calibration *is* the truth (no
  calibration error is simulated), so the rerun would equal the full run by construction: it
  is not rerun (with_truth_deg = full_deg, share 0) but reported, so that the table has the row
  a capture with calibration noise will fill;
- ``albedo``: the center image divided by the true albedo (times its mean over the skin), so the
  shape from shading sees uniform skin, the thesis's assumption;
- ``coarse_geometry``: the subject's true wrinkle-free mesh (same UV layout) instead of the
  RBF-deformed generic head.

One more substitution is not an attribution stage but the run's oracle
(validation.scoring.oracle): the true center-view normals (``true_normals``) in place of the
recovered ones.

The score is the median NDM error over the wrinkle texels (UV space) on a few expressions; a
stage's share is (E_full − E_with_truth) / E_full, clipped at 0 (a truth that does not help
takes no share).
"""

from __future__ import annotations

import numpy as np

from facedetail.acquisition.reconstruct import ReconParams, Reconstructor
from facedetail.formats.capture_format import Capture
from facedetail.formats.mesh_io import TriMesh

STAGES = ("markers", "light", "albedo", "coarse_geometry")
EXACT_IN_SYNTHETIC = ("light",)   # the capture's own input is the truth: nothing to replace


class TruthReconstructor(Reconstructor):
    """The method with one input replaced by the truth (validation only: facedetail never
    sees the truth)."""

    def __init__(self, capture: Capture, params: ReconParams, truth, stage: str | None):
        super().__init__(capture, params)
        self.truth, self.stage = truth, stage
        self.skin = truth.doc.get("region_codes", {"skin": 1})["skin"]

    def markers(self, expression, images, prior):
        sm = super().markers(expression, images, prior)
        if self.stage == "markers":
            sm.positions_mm = self.truth.markers_mm(expression).copy()
            sm.found = np.ones(len(sm.positions_mm), bool)
        return sm

    def load_images(self, expression):
        images = super().load_images(expression)
        if self.stage == "albedo":
            tv = self.truth.view(expression, "center")
            skin = tv.mask & (tv.labels == self.skin)
            mean = tv.albedo[skin].mean(axis=0)
            a = np.where(tv.mask[..., None], np.maximum(tv.albedo, 1e-3), 1.0)
            images["center"] = (images["center"] / a * mean).astype(np.float32)
        return images

    def true_normals(self, front):
        """The truth's center-view normals in the camera frame (H, W, 3), valid where the truth
        sees a surface inside the front's mask (what the methods may estimate)."""
        tv = self.truth.view(front.expression, "center")
        n = tv.normal / np.maximum(np.linalg.norm(tv.normal, axis=-1, keepdims=True), 1e-12)
        R = self.capture.cameras["center"].R_w2c
        return (n.reshape(-1, 3) @ R.T).reshape(n.shape).astype(np.float32), tv.mask & front.mask

    def coarse_geometry(self, expression, deformed):
        if self.stage == "coarse_geometry":
            m = self.truth.mesh(expression, "smooth")
            return TriMesh(m.vertices, m.faces, m.uv)
        return super().coarse_geometry(expression, deformed)


def wrinkle_medians(rec: Reconstructor, methods, scorer, gm_uv, exprs: list[str]) -> dict:
    """Per method, the median NDM error over the wrinkle texels of ``exprs``: each expression's
    markers and coarse head (``rec``'s, with its stage's truth) computed once and shared by the
    methods (Reconstructor.results, as the reconstruction itself does)."""
    errs: dict = {m: [] for m in methods}
    for e, k, res, neu in rec.results(exprs, methods):
        if e != rec.capture.neutral:
            _, _, ndm_uv, valid_uv = rec.ndms(res, neu)
            errs[methods[k]].append(_wrinkle_errors(scorer, gm_uv, e, ndm_uv, valid_uv))
    return {m: _median(errs[m]) for m in methods}


def _wrinkle_errors(scorer, gm_uv, e, ndm_uv, valid_uv) -> np.ndarray:
    ut = scorer.uv_truth(ndm_uv.shape[0], gm_uv)
    return scorer.ndm_errors(ndm_uv, valid_uv, e, ut)["wrinkle"]


def _median(errs: list) -> float:
    allerr = np.concatenate(errs)
    return float(np.median(allerr)) if len(allerr) else 0.0


def recon_wrinkle_median(recon, scorer, gm_uv, exprs: list[str]) -> float:
    """The same median from a stored reconstruction (the full run: nothing replaced)."""
    errs = []
    for e in exprs:
        uv = recon.layers(e, "uv")
        errs.append(_wrinkle_errors(scorer, gm_uv, e, uv["ndm"], uv["ndm_valid"]))
    return _median(errs)


def attribute(capture: Capture, truth, scorer, gm_uv, methods, n_expressions: int,
              recons: dict | None = None) -> dict:
    """Per method: the full run's wrinkle-NDM median, each stage's rerun and its share.
    ``recons`` ({method: Reconstruction} of this capture, default params): the full run's
    figure is read from them instead of recomputed (the same numbers)."""
    from validation.scoring.score import ordered_map

    exprs = [e for e in capture.expressions if e != capture.neutral][:n_expressions]
    err: dict = {}
    if recons:                   # the full run: nothing replaced, already reconstructed
        for m in methods:
            if m in recons:
                err[(m, None)] = recon_wrinkle_median(recons[m], scorer, gm_uv, exprs)
    jobs = [(stage, [m for m in methods if (m, stage) not in err])
            for stage in (None,) + STAGES if stage not in EXACT_IN_SYNTHETIC]
    jobs = [(stage, todo) for stage, todo in jobs if todo]

    def rerun(job):
        stage, todo = job
        rec = TruthReconstructor(capture, ReconParams(method=todo[0]), truth, stage)
        return wrinkle_medians(rec, todo, scorer, gm_uv, exprs)

    # the stages two at a time (one per core), every method on each stage's shared front end
    for (stage, _), medians in zip(jobs, ordered_map(rerun, jobs)):
        for m, v in medians.items():
            err[(m, stage)] = v
    out = {}
    for m in methods:
        full = err[(m, None)]
        entry = {"full_deg": full}
        for stage in STAGES:
            e = err.get((m, stage), full)            # EXACT_IN_SYNTHETIC: the full run's
            entry[f"{stage}.with_truth_deg"] = e
            entry[f"{stage}.share"] = max(0.0, (full - e) / full) if full > 0 else 0.0
        out[m] = entry
    return out
