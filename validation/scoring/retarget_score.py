"""Retargeting fidelity (thesis Fig. 26): a subject's recovered NDM applied to another head.

The second identity of the preset is generated (not rendered: only its geometry is needed) with
the same expression controls; its true neutral normals in UV space stand for the target model,
and its true expression normals are what the retargeted details should give. Both transfers of
facedetail.synthesis.retarget are scored: ``world`` (the thesis's direct addition) and ``tangent``
(through local surface frames).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from facedetail.formats.recon_format import Reconstruction
from facedetail.geometry.vectors import unit
from facedetail.synthesis.retarget import retarget_tangent, retarget_world
from validation.scoring.metrics_normals import angular_error_deg, angular_stats
from validation.scoring.score import (
    WRINKLE_THRESHOLD_DEG,
    ordered_map,
    resample_mask,
    resample_uv,
)


@dataclass
class RetargetTruth:
    """What every method's retargeting is scored against, at UV size T."""

    source_neutral: np.ndarray     # (T, T, 3) the subject's true neutral normals
    target_neutral: np.ndarray     # (T, T, 3) the other head's
    want: dict                     # expression -> (T, T, 3) the other head's true normals
    mask: dict                     # expression -> (T, T) bool, its texels
    wrinkle: dict                  # expression -> (T, T) bool, its wrinkle texels


def retarget_truth(truth, target_head, expressions, size: int) -> RetargetTruth:
    """The other head's geometry for the neutral and ``expressions`` (computed once for every
    method: it is most of the cost)."""
    src0 = unit(resample_uv(truth.uv_maps(truth.neutral).normal_detailed, size))
    g0 = target_head.geometry(truth.controls(truth.neutral))
    tgt0 = unit(resample_uv(g0.normals_detailed_uv, size))

    def one(e):             # the expressions in threads: the head's geometry is numpy's work
        g = target_head.geometry(truth.controls(e))
        differ = angular_error_deg(np.where(g.uv_mask[..., None], g.normals_detailed_uv, [0, 0, 1]),
                                   np.where(g.uv_mask[..., None], g.normals_smooth_uv, [0, 0, 1]))
        return (unit(resample_uv(g.normals_detailed_uv, size)), resample_mask(g.uv_mask, size),
                resample_uv((differ > WRINKLE_THRESHOLD_DEG).astype(np.float32), size) > 0.25)

    want, mask, wrinkle = {}, {}, {}
    for e, (w, m, wr) in zip(expressions, ordered_map(one, expressions)):
        want[e], mask[e], wrinkle[e] = w, m, wr
    return RetargetTruth(src0, tgt0, want, mask, wrinkle)


def score_retarget(recon: Reconstruction, truth, target_head, expressions,
                   target: RetargetTruth | None = None) -> dict:
    """Per transfer: angular error stats over the target's skin texels and its wrinkle texels.

    target_head : a head from synthetic_capture.head.make_head (the other identity); target :
    its retarget_truth at the reconstruction's UV size, if already computed.
    """
    size = recon.layers(truth.neutral, "uv")["ndm"].shape[0]
    t = target or retarget_truth(truth, target_head, expressions, size)
    pooled: dict[str, list] = {"world.skin": [], "tangent.skin": [], "world.wrinkle": [],
                               "tangent.wrinkle": []}
    for e in expressions:
        uv = recon.layers(e, "uv")
        m = uv["ndm_valid"] & t.mask[e]
        for name, n in (("world", retarget_world(uv["ndm"], t.target_neutral)),
                        ("tangent", retarget_tangent(uv["ndm"], t.source_neutral,
                                                     t.target_neutral))):
            err = angular_error_deg(n[m], t.want[e][m])
            pooled[f"{name}.skin"].append(err)
            pooled[f"{name}.wrinkle"].append(err[t.wrinkle[e][m]])
    out: dict = {}
    for k, v in pooled.items():
        kind, region = k.split(".")
        out.setdefault(kind, {})[region] = {"angular_error_deg": angular_stats(np.concatenate(v))}
    return out
