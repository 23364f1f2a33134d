"""Acquisition speed (thesis Ch. 3) at 1024²: seconds per expression for each method
(facedetail.acquisition.methods.METHODS), split into its stages — markers and RBF head, dense
stereo, dense fit, shading (normals), UV mapping, flow alignment and NDM — then the kernels'
figures (benchmarks/acquisition_kernels.py): the thesis kernel's megapixels per second beside a
plain numpy copy of the same arrays, in the same run.

Uses the default preset's dataset of a previous `facedetail run` (runs/default/dataset) when
there is one, else renders it first (minutes). A dataset rendered with
``light.stereo_pattern = "speckle"`` times the stereo on its speckle frames.

    python benchmarks/acquisition.py [--dataset DIR] [--expressions 3] [--methods a,b]
"""

import argparse
import runpy
import sys
import time
from pathlib import Path

import numpy as np

from facedetail.acquisition.dense_alignment import texture_flow
from facedetail.acquisition.methods import METHODS, alignment
from facedetail.acquisition.reconstruct import ReconParams, Reconstructor
from facedetail.formats.capture_format import is_complete, read_capture

ap = argparse.ArgumentParser()
ap.add_argument("--dataset", default="runs/default/dataset")
ap.add_argument("--expressions", type=int, default=3)
ap.add_argument("--methods", default=",".join(METHODS))
a = ap.parse_args()
root = Path(a.dataset)
if not is_complete(root):
    from synthetic_capture.capture import run_capture
    print(f"rendering the default dataset into {root} first ...", flush=True)
    run_capture(root, preset="default", resume=root.exists())
cap = read_capture(root)
cam = cap.cameras["center"]
exprs = [e for e in cap.expressions if e != cap.neutral][:a.expressions]
print(f"dataset {root}: {cam.width}x{cam.height}, expressions timed: {', '.join(exprs)}")
STAGES = (("markers+rbf", ("markers_s", "coarse_geometry_s")), ("stereo", ("stereo_s",)),
          ("fit", ("fit_s",)), ("shading", ("normals_s",)), ("uv", ("uv_mapping_s",)),
          ("flow", ("flow_s",)), ("ndm", ("ndm_s",)))
print(f"{'method':28s}{'s/expr':>8s}" + "".join(f"{n:>12s}" for n, _ in STAGES))
for m in a.methods.split(","):
    rec = Reconstructor(cap, ReconParams(method=m))
    neu = rec.expression(cap.neutral, None)
    prior = np.where(neu.markers.found[:, None], neu.markers.positions_mm,
                     neu.coarse[rec.marker_vertices])
    rows = []
    for e in exprs:
        t0 = time.perf_counter()
        res = rec.expression(e, prior)
        t1 = time.perf_counter()
        rec.ndms(res, neu)
        res.timings["ndm_s"] = time.perf_counter() - t1
        if alignment(m) == "flow":    # the flow alone (it is inside ndm_s too)
            t2 = time.perf_counter()
            texture_flow(neu.uv_texture, neu.uv_valid, res.uv_texture, res.uv_valid)
            res.timings["flow_s"] = time.perf_counter() - t2
        rows.append([time.perf_counter() - t0 - res.timings.get("flow_s", 0.0)]
                    + [sum(res.timings.get(k, 0.0) for k in keys) for _, keys in STAGES])
    med = np.median(np.array(rows), axis=0)
    print(f"{m:28s}{med[0]:8.2f}" + "".join(f"{x:12.2f}" for x in med[1:]), flush=True)
sys.argv = [sys.argv[0]]
runpy.run_path(str(Path(__file__).with_name("acquisition_kernels.py")), run_name="__main__")
