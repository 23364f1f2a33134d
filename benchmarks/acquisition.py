"""Acquisition speed (thesis Ch. 3) at 1024²: seconds per expression for each normal-recovery
method, then the kernels' figures (benchmarks/acquisition_kernels.py): the thesis kernel's
megapixels per second beside a plain numpy copy of the same arrays, in the same run.

Uses the default preset's dataset of a previous `facedetail run` (runs/default/dataset) when
there is one, else renders it first (minutes).

    python benchmarks/acquisition.py [--dataset DIR] [--expressions 3]
"""

import argparse
import runpy
import sys
import time
from pathlib import Path

import numpy as np

from facedetail.acquisition.normal_methods import NORMAL_METHODS
from facedetail.acquisition.reconstruct import ReconParams, Reconstructor
from facedetail.formats.capture_format import is_complete, read_capture

ap = argparse.ArgumentParser()
ap.add_argument("--dataset", default="runs/default/dataset")
ap.add_argument("--expressions", type=int, default=3)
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
print(f"{'method':24s}{'s/expr':>10s}{'of which normals':>18s}")
for m in NORMAL_METHODS:
    rec = Reconstructor(cap, ReconParams(method=m))
    neu = rec.expression(cap.neutral, None)
    prior = np.where(neu.markers.found[:, None], neu.markers.positions_mm,
                     neu.coarse[rec.marker_vertices])
    times, normals = [], []
    for e in exprs:
        t0 = time.perf_counter()
        res = rec.expression(e, prior)
        rec.ndms(res, neu)
        times.append(time.perf_counter() - t0)
        normals.append(res.timings["normals_s"])
    print(f"{m:24s}{np.median(times):10.2f}{np.median(normals):18.2f}", flush=True)
sys.argv = [sys.argv[0]]
runpy.run_path(str(Path(__file__).with_name("acquisition_kernels.py")), run_name="__main__")
