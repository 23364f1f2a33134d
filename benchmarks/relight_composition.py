"""The whole-result relighting of a stereo method's expressions, with its NDM put back on its own
head two ways, beside the head alone (``none_stereo``), like for like under the run's unseen
lights: the thesis's composition ``normalise(n_head(e) + NDM)`` (Fig. 13; what `facedetail run`
scores), the detail counted once, ``normalise(n_head(neutral) + NDM)`` (rendered on the
expression's head: the NDM less the two heads' normal difference), and the NDM's fine band
alone on the expression's head (``split_by_scale`` at 4 texels: the coarse change dropped). See
benchmarks/ndm_composition.py for the same comparison on the normals.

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
from facedetail.formats.mesh_io import vertex_normals
from facedetail.formats.recon_format import Reconstruction
from facedetail.geometry.surface_maps import uv_attribute, uv_texel_grid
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


def uv_normals(vertices, size):
    grid = uv_texel_grid(generic.uv, generic.faces, size)
    return uv_attribute(vertex_normals(vertices, generic.faces), generic.faces, grid)[0]


neutral = recon.coarse_mesh(capture.neutral).vertices
print(f"{'expression':14s}{'column':34s}{'all skin':>10s}{'wrinkles':>10s}")
for e in report["relight"]["expressions"]:
    ref, mask, tv = bench.truth_images(e, lights)
    head = recon.coarse_mesh(e).vertices
    uv = recon.layers(e, "uv")
    ndm, valid = uv["ndm"], uv["ndm_valid"]
    once = ndm - (uv_normals(head, ndm.shape[0]) - uv_normals(neutral, ndm.shape[0]))
    imgs = {"none_stereo (head alone)": bench.recon_images(head, None, None, lights),
            "thesis: n_head(e) + NDM": bench.recon_images(head, ndm, valid, lights),
            "once: n_head(neutral) + NDM": bench.recon_images(head, once.astype(np.float32),
                                                             valid, lights),
            "fine band: n_head(e) + NDM_fine": bench.recon_images(
                head, split_by_scale(np.where(valid[..., None], ndm, 0), valid, 4.0)[1],
                valid, lights)}
    common = common_valid([cov for _, cov in imgs.values()], mask)
    wrinkle = common & scorer._wrinkle_pixels(e, tv)
    peak = peak_of(ref, common)
    for k, (img, _) in imgs.items():
        skin = image_scores(img, ref, common, peak)["psnr_db"]
        wr = image_scores(img, ref, wrinkle, peak, full=False)["psnr_db"]
        print(f"{e:14s}{k:34s}{skin:10.2f}{wr:10.2f}", flush=True)
