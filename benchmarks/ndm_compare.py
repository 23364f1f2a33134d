"""Two methods' UV NDMs from a finished run, pooled over a chosen set of expressions, on the
texels both of them and the truth share, beside ``none`` (an all-zero NDM) on the same texels.

    python benchmarks/ndm_compare.py RUN METHOD_A METHOD_B [--skip E1,E2,...]

RUN: a `facedetail run` folder (RUN/dataset, RUN/recon_<method>). ``--skip``: expressions left
out, e.g. those a variant's parameters were chosen on, so the figure is out of sample. Prints the
pooled median wrinkle error of each method and of none, and the texel count.
"""

import argparse
import sys

import numpy as np

from facedetail.errors import FaceDetailError
from facedetail.formats.mesh_io import read_ply
from facedetail.formats.recon_format import Reconstruction
from validation.scoring.comparison import NONE
from validation.scoring.score import Scorer

ap = argparse.ArgumentParser()
ap.add_argument("run")
ap.add_argument("methods", nargs=2)
ap.add_argument("--skip", default="", help="expressions to leave out, comma separated")
a = ap.parse_args()


def main(a) -> None:
    scorer = Scorer.open(f"{a.run}/dataset")
    cap = scorer.capture
    gm_uv = read_ply(f"{a.run}/dataset/{cap.generic_head}").uv[cap.markers.vertex_indices]
    recons = {m: Reconstruction(f"{a.run}/recon_{m}") for m in a.methods}
    skip = {e for e in a.skip.split(",") if e}
    unknown = skip - set(cap.all_expressions)
    if unknown:
        raise SystemExit(f"ndm_compare: --skip: not expressions of {a.run}/dataset: "
                         f"{', '.join(sorted(unknown))}")
    errors: dict = {m: [] for m in [*a.methods, NONE]}
    exprs = [e for e in cap.all_expressions if e != cap.neutral and e not in skip]
    for e in exprs:
        layers = {m: r.layers(e, "uv") for m, r in recons.items()}
        shared = np.logical_and.reduce([lay["ndm_valid"] for lay in layers.values()])
        truth = scorer.uv_truth(shared.shape[0], gm_uv)
        for m, lay in layers.items():
            errors[m].append(scorer.ndm_errors(lay["ndm"], shared, e, truth)["wrinkle"])
        zero = np.zeros_like(lay["ndm"])
        errors[NONE].append(scorer.ndm_errors(zero, shared, e, truth)["wrinkle"])
    print(f"{len(exprs)} expressions ({len(skip)} left out), UV NDM over the wrinkle texels:")
    for m, errs in errors.items():
        pooled = np.concatenate(errs)
        print(f"  {m:32s} median {np.median(pooled):.3f} deg   ({len(pooled)} texels)")


try:
    main(a)
except FaceDetailError as exc:      # a missing run folder or reconstruction: one line
    sys.exit(f"ndm_compare: {exc}")
