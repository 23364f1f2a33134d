"""Does the shading solve gain from all three views (issue #15, item 4)? The method's normal
solve is run in the left and right views too, on the same coarse head, each view's normals
are mapped into UV, and the three are averaged per texel (weights: cosine of the head's
normal with the direction to the camera, to the power p). The UV NDM of each fusion is scored
against the truth on the texels the center view's NDM covers (like for like), with the 3.4
filter, beside the center view alone and the left and right views without it.

    python benchmarks/sfs_views.py DATASET [--method M] [EXPRESSION ...]

M: a registered method (default stereo_coarse_guided_reshade); without expressions, the two
most wrinkled ones of the default preset (surprise, novel_01). Prints the median angular
error (deg) over the skin and the wrinkle texels, pooled over the expressions. If the views'
errors were the sensor's noise, averaging three would cut them; if they stay, the error is
what the views share (albedo, coarse head, light, the solve's own prior).
"""

import argparse
import time

import numpy as np

from facedetail.acquisition.methods import coarse_stage, normal_method
from facedetail.acquisition.ndm import normal_difference_map
from facedetail.acquisition.normal_methods import NORMAL_METHODS
from facedetail.acquisition.reconstruct import ReconParams, make_reconstructor, skip_mask
from facedetail.formats.capture_format import read_capture
from facedetail.formats.mesh_io import vertex_normals
from facedetail.geometry.surface_maps import sample_view_into_uv, uv_attribute, view_maps
from facedetail.geometry.vectors import unit
from validation.scoring.score import Scorer

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("dataset")
ap.add_argument("--method", default="stereo_coarse_guided_reshade")
ap.add_argument("expressions", nargs="*", default=["surprise", "novel_01"])
args = ap.parse_args()

cap = read_capture(args.dataset)
rec = make_reconstructor(cap, ReconParams(method=args.method))
scorer = Scorer.open(args.dataset)
stages = sorted({coarse_stage(args.method), "markers"}, key=("markers", "stereo").index)
SIDES = ("left", "right")


def view_normals_uv(front, images, v):
    """The method's normals from view ``v`` on the front's coarse head, in UV: ((T, T, 3),
    (T, T) valid), as Reconstructor.recover does for the center view."""
    cam, x, faces = cap.cameras[v], front.coarse, rec.generic.faces
    view = view_maps(x, faces, rec.generic.uv, cam)
    px = cam.project(np.where(front.markers.found[:, None], front.markers.positions_mm,
                              x[rec.marker_vertices]))
    radius = 0.5 * cap.markers.diameter_mm * cam.K[0, 0] / np.median(view.depth[view.mask]) \
        + rec.params.marker_skip_dilate_px * rec.scale
    mask = view.mask & ~skip_mask(view, rec.labels, px, radius)
    to_cam = lambda a: (a.reshape(-1, 3) @ cam.R_w2c.T).reshape(a.shape)   # noqa: E731
    light = to_cam(cap.light.direction_to_light(view.position.reshape(-1, 3))
                   .reshape(view.position.shape)).astype(np.float32)
    n_cam, valid = NORMAL_METHODS[normal_method(args.method)](
        images[v], light, mask, to_cam(view.normal).astype(np.float32))
    n = (n_cam.reshape(-1, 3) @ cam.R_w2c).reshape(n_cam.shape).astype(np.float32)
    uv, ok = sample_view_into_uv(n, valid & mask, cam, view, front.texel_pos, front.texel_mask)
    return unit(uv), ok


def all_views(e, prior):
    """view -> (UV normals, valid, cosine of the head's normal with the view), and the
    expression's front."""
    front = rec.fronts(e, prior, stages)[coarse_stage(args.method)]
    res = rec.recover(front, args.method)
    images = rec.load_images(e)
    tn = unit(uv_attribute(vertex_normals(front.coarse, rec.generic.faces), rec.generic.faces,
                           rec.grid)[0])
    out = {}
    for v in ("center", *SIDES):
        n, ok = (res.uv_normals, res.uv_valid) if v == "center" else \
            view_normals_uv(front, images, v)
        d = unit(cap.cameras[v].centre_mm - front.texel_pos)
        out[v] = (n, ok, np.clip((d * tn).sum(-1), 0, 1))
    return out, front


def fused(views, p, which):
    acc = sum(np.where(ok[..., None], n, 0) * (ok * cos ** p)[..., None]
              for n, ok, cos in (views[v] for v in which))
    return unit(acc).astype(np.float32)


CANDIDATES = {"center alone": (0, ("center",)), **{f"three views, p={p}": (p, ("center", *SIDES))
                                                  for p in (0, 1, 2, 4)},
              "left and right, p=1": (1, SIDES)}
t0 = time.perf_counter()
neutral, front = all_views(cap.neutral, None)
prior = np.where(front.markers.found[:, None], front.markers.positions_mm,
                 front.coarse[rec.marker_vertices])
ut = scorer.uv_truth(rec.params.uv_size, scorer.generic_uv_markers)
pooled = {k: ([], []) for k in [*CANDIDATES, "none"]}
for e in args.expressions:
    views, _ = all_views(e, prior)
    ok = normal_difference_map(views["center"][0], views["center"][1], neutral["center"][0],
                               neutral["center"][1])[1]
    for name, (p, which) in CANDIDATES.items():
        ndm, _ = normal_difference_map(fused(views, p, which), ok, fused(neutral, p, which), ok)
        err = scorer.ndm_errors(rec.filtered(ndm, ok), ok, e, ut)
        pooled[name][0].append(err["skin"])
        pooled[name][1].append(err["wrinkle"])
    err = scorer.ndm_errors(np.zeros_like(ndm), ok, e, ut)
    pooled["none"][0].append(err["skin"])
    pooled["none"][1].append(err["wrinkle"])
    print(f"{e}: {time.perf_counter() - t0:.0f} s", flush=True)
print(f"{'UV NDM, median (deg)':28s}{'skin':>8s}{'wrinkles':>10s}   ({args.method})")
for name, (skin, wr) in pooled.items():
    print(f"{name:28s}{np.median(np.concatenate(skin)):8.3f}"
          f"{np.median(np.concatenate(wr)):10.3f}")
