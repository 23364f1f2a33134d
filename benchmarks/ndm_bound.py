"""How far can a shading step take the UV NDM? The true center-view normals (the oracle) run
through the methods' own front end on each coarse stage — the thesis's RBF head on the markers
(``oracle_normals``) and the head fitted to dense stereo (``stereo_oracle_normals``) — and are
scored like a method beside ``none`` (no detail): what is left of their wrinkle error is the
coarse head's UV placement, the resampling and the 3.4 filter, not the normals.

    python benchmarks/ndm_bound.py DATASET [--out DIR]

DATASET: a finished capture (with ``light.stereo_pattern = "speckle"`` the stereo stage uses its
speckle frames). Prints the UV NDM wrinkle median of each oracle, of none, and their ratio.
"""

import argparse
import contextlib
import io
import json
from pathlib import Path

from facedetail.acquisition.reconstruct import ReconParams, recon_doc, reconstruct_into
from facedetail.formats.capture_format import read_capture
from facedetail.formats.recon_format import staged_folder, write_reconstruction_json
from validation.score_cli import score_reconstruction
from validation.scoring.oracle import ORACLE, STEREO_ORACLE, OracleReconstructor

ap = argparse.ArgumentParser()
ap.add_argument("dataset")
ap.add_argument("--out", default="runs/ndm_bound")
a = ap.parse_args()
cap = read_capture(a.dataset)
out = Path(a.out)
params = [ReconParams(method=m) for m in (ORACLE, STEREO_ORACLE)]
rec = OracleReconstructor(cap, params[0])
stages = [out / f"recon_{p.method}" for p in params]
for s in stages:
    s.parent.mkdir(parents=True, exist_ok=True)
key = "ndm_uv.{}.wrinkle.angular_error_deg.median"
with staged_folder(stages[0]) as s0, staged_folder(stages[1]) as s1:
    entries = reconstruct_into(cap, params, [s0, s1], reconstructor=rec)
    for p, s, e in zip(params, (s0, s1), entries):
        write_reconstruction_json(s, recon_doc(cap, p, e, 0.0))
print(f"{'column':26s}{'UV NDM wrinkles (deg)':>24s}{'x none':>10s}{'head to truth (mm)':>20s}")
for p, s in zip(params, stages):
    with contextlib.redirect_stdout(io.StringIO()):      # its own table: not wanted here
        score_reconstruction(a.dataset, s, out / f"score_{p.method}")
    m = json.loads((out / f"score_{p.method}" / "report.json").read_text())["metrics"]
    none = m[key.format("none")]
    own = m[key.format(p.method)]
    print(f"{p.method:26s}{own:24.2f}{own / none:10.2f}"
          f"{m['geometry.coarse_to_true_mm.mean']:20.3f}", flush=True)
print(f"{'none':26s}{none:24.2f}{1.0:10.2f}")
