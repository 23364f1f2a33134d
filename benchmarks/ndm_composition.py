"""How should a captured expression's NDM be put back on a head? Its detailed normals in UV,
scored against the truth's, three ways:

- ``head``: the expression's coarse head alone (no detail);
- ``thesis``: normalise(n_head(e) + NDM(e)), the thesis's composition (Fig. 13), which
  facedetail.synthesis.synthesizer.detailed_normals_uv and the whole-result relighting use;
- ``neutral + NDM``: normalise(n_head(neutral) + NDM(e)).

The NDM is ``N_exp - N_neu`` of the recovered normal maps, so it holds the expression's coarse
change of shape as well as its wrinkles. The expression's head already has that change (the
more so the denser the coarse stage), so the thesis's composition counts it twice; the neutral's
head plus the NDM counts it once.

    python benchmarks/ndm_composition.py DATASET RECON [EXPRESSION ...]

RECON: a reconstruction of DATASET (e.g. OUT/recon_coarse_guided of a `facedetail run`);
without expressions, every expression but the neutral. Prints the median angular error (deg)
over the skin texels every composition covers, and over the wrinkle texels, per expression and
on average.
"""

import argparse
from pathlib import Path

import numpy as np

from facedetail.formats.recon_format import Reconstruction
from facedetail.synthesis.composition import (
    COMPOSITIONS,
    HeadNormalsUV,
    detail_maps,
    detailed_normals_uv,
)
from validation.scoring.metrics_normals import angular_error_deg
from validation.scoring.score import Scorer

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("dataset")
ap.add_argument("recon")
ap.add_argument("expressions", nargs="*")
a = ap.parse_args()
scorer, recon = Scorer.open(Path(a.dataset)), Reconstruction(Path(a.recon))
truth = scorer.uv_truth(int(recon.doc["parameters"]["uv_size"]), scorer.generic_uv_markers)
generic, neutral = scorer.generic, scorer.capture.neutral
exprs = a.expressions or [e for e in recon.expressions if e != neutral]
columns = ["head", *COMPOSITIONS]
raster = HeadNormalsUV(generic, int(recon.doc["parameters"]["uv_size"]))
neutral_head = recon.coarse_mesh(neutral).vertices
rows = {k: [] for k in columns}
print(f"{'expression':28s}" + "".join(f"{k:>26s}" for k in columns) + "   (skin / wrinkles, deg)")
for e in exprs:
    uv = recon.layers(e, "uv")
    valid, head = uv["ndm_valid"], recon.coarse_mesh(e).vertices
    normals, covered = {}, valid & truth.mask
    for k in columns:
        detail = (np.zeros_like(uv["ndm"]) if k == "head"
                  else detail_maps(k, uv, head, neutral_head, raster))
        normals[k], m = detailed_normals_uv(head, generic, detail, valid, raster)
        covered &= m
    wrinkle = truth.wrinkle[e][covered]
    line = f"{e:28s}"
    for k, n in normals.items():
        err = angular_error_deg(n[covered], truth.normal[e][covered])
        skin = float(np.median(err))
        wr = float(np.median(err[wrinkle])) if wrinkle.any() else np.nan
        rows[k].append((skin, wr))
        line += f"{skin:16.2f} / {wr:7.2f}"
    print(line, flush=True)
print(f"{'mean':28s}" + "".join(f"{np.mean([s for s, _ in r]):16.2f} / "
                                 f"{np.nanmean([w for _, w in r]):7.2f}" for r in rows.values()))
