"""How much of a method's UV NDM error is where its coarse head puts the skin in UV?

For each method of a finished run, each expression's recovered UV normals (and the neutral's)
are resampled so that every texel shows its own true skin point (validation/scoring/
alignment_bound.py, from the true smooth mesh), the NDM is formed and filtered again (3.3,
3.4) and scored beside the method's own NDM and ``none``, on the texels all three cover:

    python benchmarks/ndm_alignment.py RUN METHOD [METHOD ...] [--skip e1,e2] [--per-expression]

RUN: a ``facedetail run`` folder (RUN/dataset, RUN/recon_<method>). Prints, per method, the
wrinkle texels' median tangential placement error (mm) and the UV NDM wrinkle median as
reconstructed, with the truth's placement, and for ``none``. The realigned figure reads the
truth, so it is a bound for an alignment step, never a method's result.
"""

import argparse
from functools import cache
from pathlib import Path

import numpy as np

from facedetail.acquisition.adaptive_filter import adaptive_gaussian, wrinkle_mask
from facedetail.acquisition.ndm import normal_difference_map
from facedetail.formats.capture_format import read_capture
from facedetail.formats.mesh_io import read_ply
from facedetail.formats.recon_format import Reconstruction
from facedetail.geometry.surface_maps import uv_attribute, uv_texel_grid
from facedetail.geometry.vectors import lengths
from synthetic_capture.truth_format import read_truth
from validation.scoring.alignment_bound import placement, realign
from validation.scoring.score import Scorer

ap = argparse.ArgumentParser()
ap.add_argument("run")
ap.add_argument("methods", nargs="+")
ap.add_argument("--skip", default="", help="expressions left out, comma-separated")
ap.add_argument("--per-expression", action="store_true")
a = ap.parse_args()
run = Path(a.run)
cap, truth = read_capture(run / "dataset"), read_truth(run / "dataset")
scorer = Scorer(cap, truth)
generic = read_ply(cap.root / cap.generic_head)
skip = {e for e in a.skip.split(",") if e}


@cache
def true_positions(e, size):
    """The true smooth mesh's point at each texel: read once, whichever methods are scored."""
    m = truth.mesh(e, "smooth")
    return uv_attribute(m.vertices, m.faces, uv_texel_grid(m.uv, m.faces, size))


print(f"{'method':32s}{'slide (mm)':>12s}{'NDM as is':>12s}{'truth placed':>14s}{'none':>8s}"
      "   (UV NDM wrinkle medians, deg, pooled)")
for method in a.methods:
    rec = Reconstruction(run / f"recon_{method}")
    p = rec.doc["parameters"]
    size = int(p["uv_size"])
    ut = scorer.uv_truth(size, generic.uv[cap.markers.vertex_indices])
    grid = uv_texel_grid(generic.uv, generic.faces, size)

    def maps(e):
        """An expression's recovered UV normals, valid mask and placement against the truth."""
        head_pos, head_ok = uv_attribute(read_ply(rec.root / e / "coarse.ply").vertices,
                                         generic.faces, grid)
        pos, ok = true_positions(e, size)
        uv = rec.layers(e, "uv")
        return uv, placement(head_pos, head_ok, pos, ut.normal[e], ok & ut.mask)

    def filtered(ndm, ok):
        if not p.get("filter", True):
            return ndm
        return adaptive_gaussian(ndm, ok, wrinkle_mask(lengths(ndm), ok),
                                 small=p["filter_small"], large=p["filter_large"])

    neu_uv, neu_place = maps(cap.neutral)
    neu_n, neu_ok = realign(neu_uv["normal"], neu_uv["valid"], neu_place)
    pools = {k: [] for k in ("slide", "as_is", "placed", "none")}
    for e in rec.expressions:
        if e == cap.neutral or e in skip:
            continue
        uv, where = maps(e)
        n, ok = realign(uv["normal"], uv["valid"], where)
        ndm, ndm_ok = normal_difference_map(n, ok, neu_n, neu_ok)
        placed = filtered(ndm, ndm_ok)
        common = ndm_ok & uv["ndm_valid"] & ut.mask
        rows = {"as_is": uv["ndm"], "placed": placed, "none": np.zeros_like(placed)}
        errs = {k: scorer.ndm_errors(v, common, e, ut)["wrinkle"] for k, v in rows.items()}
        if not len(errs["none"]):
            continue
        slide = where.tangential_mm[common & ut.wrinkle[e]]
        for k, v in (("slide", slide), *errs.items()):
            pools[k].append(v)
        if a.per_expression:
            print(f"  {e:30s}{np.median(slide):12.3f}" + "".join(
                f"{np.median(errs[k]):{w}.3f}" for k, w in (("as_is", 12), ("placed", 14),
                                                            ("none", 8))))
    med = {k: float(np.median(np.concatenate(v))) for k, v in pools.items()}
    print(f"{method:32s}{med['slide']:12.3f}{med['as_is']:12.3f}{med['placed']:14.3f}"
          f"{med['none']:8.3f}   x none: {med['as_is'] / med['none']:.3f} -> "
          f"{med['placed'] / med['none']:.3f}", flush=True)
