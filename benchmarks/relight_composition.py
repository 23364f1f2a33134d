"""The whole-result relighting of a stereo method's expressions, with its details put back on its
own head under each composition of facedetail.synthesis.composition (thesis: the NDM, Fig. 13;
detail_once: the NDM less the head's own change; departure: the recovered normals less the
head's), and the NDM's fine band alone (``split_by_scale`` at 4 texels: the coarse change
dropped), beside the head alone (``none_stereo``), like for like under the run's unseen lights.
See benchmarks/ndm_composition.py for the same comparison on the normals.

    python benchmarks/relight_composition.py RUN [--method stereo_coarse_guided_reshade]

RUN: the folder of a `facedetail run` on a speckle capture (its dataset, its reconstructions and
its cache of the truth's renders). Prints PSNR (dB) on all skin and on the wrinkle pixels per
relit expression.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from facedetail.formats.capture_format import read_capture
from facedetail.formats.recon_format import Reconstruction
from facedetail.synthesis.composition import COMPOSITIONS, HeadNormalsUV, detail_maps
from validation.relighting.relight import RelightBench, image_scores, peak_of, unseen_lights
from validation.scoring.comparison import common_valid
from validation.scoring.metrics_normals import split_by_scale
from validation.scoring.score import Scorer

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("run")
ap.add_argument("--method", default="stereo_coarse_guided_reshade")
a = ap.parse_args()
run = Path(a.run)
report = json.loads((run / "report" / "report.json").read_text())["metadata"]
scorer = Scorer.open(run / "dataset")
capture, truth, generic = read_capture(run / "dataset"), scorer.truth, scorer.generic
recon = Reconstruction(run / f"recon_{a.method}")
lights = unseen_lights(capture, len(report["relight"]["lights_mm"]))
bench = RelightBench(capture, truth, generic, spp=int(report["relight"]["spp"]),
                     cache=run / "cache")


neutral = recon.coarse_mesh(capture.neutral).vertices
print(f"{'expression':14s}{'column':34s}{'all skin':>10s}{'wrinkles':>10s}")
for e in report["relight"]["expressions"]:
    ref, mask, tv = bench.truth_images(e, lights)
    head = recon.coarse_mesh(e).vertices
    uv = recon.layers(e, "uv")
    ndm, valid = uv["ndm"], uv["ndm_valid"]
    raster = HeadNormalsUV(generic, ndm.shape[0])
    imgs = {"none_stereo (head alone)": bench.recon_images(head, None, None, lights)}
    for c in COMPOSITIONS:
        imgs[c] = bench.recon_images(head, detail_maps(c, uv, head, neutral, raster), valid,
                                     lights)
    imgs["fine band: n_head(e) + NDM_fine"] = bench.recon_images(
        head, split_by_scale(np.where(valid[..., None], ndm, 0), valid, 4.0)[1], valid, lights)
    common = common_valid([cov for _, cov in imgs.values()], mask)
    wrinkle = common & scorer._wrinkle_pixels(e, tv)
    peak = peak_of(ref, common)
    for k, (img, _) in imgs.items():
        skin = image_scores(img, ref, common, peak)["psnr_db"]
        wr = image_scores(img, ref, wrinkle, peak, full=False)["psnr_db"]
        print(f"{e:14s}{k:34s}{skin:10.2f}{wr:10.2f}", flush=True)
