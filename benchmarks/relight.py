"""The relighting's renders: one pass under all the unseen lights (multilight.py, what the run
uses) against one Mitsuba ``direct`` render per light (what it used before), in one process.

    python benchmarks/relight.py RUN [--repeat 3] [--ref-spp 64]

RUN: the folder of a `facedetail run` (its dataset). For the relit expression with the most
wrinkles, on the center camera at the run's samples per pixel: seconds for the true detailed
head under the run's lights both ways (best of ``--repeat``, the two interleaved), and each
way's noise: the RMS difference on the skin from a one-pass render at ``--ref-spp`` samples
(both estimators are unbiased, so the difference is their noise), relative to the mean.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from facedetail.formats.capture_format import read_capture
from facedetail.formats.mesh_io import vertex_normals
from synthetic_capture.rig.relight import projector
from synthetic_capture.rig.scene import MeshScene
from synthetic_capture.truth_format import read_truth
from validation.relighting.relight import TARGET_MM, unseen_lights

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("run")
ap.add_argument("--repeat", type=int, default=3)
ap.add_argument("--ref-spp", type=int, default=64)
a = ap.parse_args()
run = Path(a.run)
meta = json.loads((run / "report" / "report.json").read_text())["metadata"]
capture, truth = read_capture(run / "dataset"), read_truth(run / "dataset")
expr, spp = meta["relight"]["expressions"][0], int(meta["relight"]["spp"])
lights = unseen_lights(capture, len(meta["relight"]["lights_mm"]))
mesh = truth.mesh(expr, "detailed")
lt = capture.light
light = projector(lt.position_mm, TARGET_MM, fov_deg=lt.fov_deg, intensity=lt.intensity)
albedo = truth.albedo()["albedo"]
cam = {"center": capture.cameras["center"]}


def scene(n_lights: int, samples: int) -> MeshScene:
    """The true head's scene with ``n_lights`` projectors, placed at the first unseen lights."""
    sc = MeshScene(cam, mesh.faces, mesh.uv, mesh.vertices,
                   vertex_normals(mesh.vertices, mesh.faces), albedo, light,
                   ambient=capture.ambient, spp=samples, lights=n_lights)
    for k, pos in enumerate(lights[:n_lights]):
        sc.set_light(pos, TARGET_MM, index=k)
    return sc


per_light, one_pass = scene(1, spp), scene(len(lights), spp)


def direct_each(seed):
    out = []
    for pos in lights:
        per_light.set_light(pos, TARGET_MM)
        out.append(per_light.render_rgb("center", seed)[0])
    return out


def one(seed):
    return one_pass.render_lights("center", seed)[0]


times = {"direct, one render per light": [], "one pass (multilight)": []}
images = {}
for r in range(a.repeat + 1):                   # the first round compiles the kernels
    for name, fn in zip(times, (direct_each, one)):
        t0 = time.perf_counter()
        images[name] = fn(seed=r)
        if r:
            times[name].append(time.perf_counter() - t0)
ref = scene(len(lights), a.ref_spp).render_lights("center", 1000)[0]
tv = truth.view(expr, "center")
skin = tv.mask & (tv.labels == truth.doc.get("region_codes", {"skin": 1})["skin"])
print(f"{expr}, {len(lights)} lights, {spp} spp, {skin.sum()} skin pixels "
      f"(reference: one pass at {a.ref_spp} spp)")
base = min(times["direct, one render per light"])
for name, t in times.items():
    noise = np.mean([np.sqrt(np.mean((i[skin] - r_[skin]) ** 2)) / r_[skin].mean()
                     for i, r_ in zip(images[name], ref)])
    print(f"  {name:32s} {min(t):6.2f} s  ({min(t) / base:.2f}x)  noise {noise:.4f} of the mean")
