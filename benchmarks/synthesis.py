"""Interactive editing (thesis 4.3.1): one edit — 8 regional QPs, texture and NDM synthesis at
1024², the RBF deformation of the generic head — in at most 33 ms on 2 cores.

Prints the edit's milliseconds (median of 50 edits along a drag of one feature point), and then
the kernels' figures from benchmarks/synthesis_kernels.py: the active-set QP's time per solve
beside SciPy's SLSQP on the same problems, and the RBF's time per 100k vertices.

    python benchmarks/synthesis.py [--size 1024] [--prototypes 20] [--edits 50]
"""

import argparse
import runpy
import sys
import time
from pathlib import Path

import numpy as np

from facedetail.synthesis.synthesizer import PrototypeSet, Synthesizer

ap = argparse.ArgumentParser()
ap.add_argument("--size", type=int, default=1024)
ap.add_argument("--prototypes", type=int, default=20)
ap.add_argument("--edits", type=int, default=50)
ap.add_argument("--analytic", action="store_true",
                help="use the rig's analytic stand-in head instead of the procedural one")
a = ap.parse_args()

if a.analytic:
    from synthetic_capture.rig.analytic import PRESETS, make_head
else:
    from synthetic_capture.head import PRESETS, make_head  # the default generic head

head = make_head(0, PRESETS["default"].resolution)
generic, mv = head.generic_head()
rng = np.random.default_rng(0)
m, T = a.prototypes, a.size
base = generic.vertices[mv]
markers = np.stack([base] + [base + rng.normal(0, 3.0, base.shape) for _ in range(m - 1)])
# the prototypes' details cover the face: texels whose UV is near a marker's
tu = (np.arange(T) + 0.5) / T
U, V = np.meshgrid(tu, tu)
uvm = generic.uv[mv]
face = np.zeros((T, T), bool)
for u0, v0 in uvm:
    face |= (U - u0) ** 2 + (V - v0) ** 2 < 0.12 ** 2
ndm = (rng.normal(0, 0.05, (m, T, T, 3)) * face[..., None]).astype(np.float32)
tex = rng.random((m, T, T, 3), dtype=np.float32)
valid = np.broadcast_to(face, (m, T, T)).copy()
protos = PrototypeSet([f"p{i}" for i in range(m)], list(head.marker_ids), markers, ndm, tex,
                      valid, generic, mv, markers[0])
t0 = time.perf_counter()
synth = Synthesizer(protos)
setup = time.perf_counter() - t0

times = []
target = markers[3].copy()
drag = rng.normal(0, 1, 3)
ids = list(head.marker_ids)
k = ids.index("nose_tip") if "nose_tip" in ids else len(ids) // 2
for i in range(a.edits + 5):
    target[k] = markers[3][k] + 0.2 * i * drag  # drag one feature point (the nose tip)
    t0 = time.perf_counter()
    synth.synthesize(target)
    times.append(time.perf_counter() - t0)
ms = np.array(times[5:]) * 1e3
print(f"edit at {T}x{T}, {m} prototypes, {len(generic.vertices)}-vertex generic head: "
      f"median {np.median(ms):.1f} ms (p90 {np.percentile(ms, 90):.1f}, min {ms.min():.1f}) "
      f"over {a.edits} edits; target <= 33 ms: {'met' if np.median(ms) <= 33 else 'NOT met'}; "
      f"one-off setup {setup:.2f} s")
sys.stdout.flush()
sys.argv = [sys.argv[0]]
runpy.run_path(str(Path(__file__).with_name("synthesis_kernels.py")), run_name="__main__")
