"""Writing synthesised expressions: one edit, or a motion-capture sequence.

OUT/
  synthesis.json            weights per region, G_new, the request and its clamping, timings,
                            and ``degradations``: the QPs that did not converge (empty if none)
  texture_uv.exr|png        the synthesised texture (linear EXR; sRGB PNG to look at)
  ndm_uv.exr                the detail map in UV space (layers ndm, valid): the blended NDM,
                            or under ``composition`` detail_once the blended NDM less the
                            prototypes' coarse change (facedetail.synthesis.composition)
  ndm_image.exr             the same map in the neutral's center image (layers ndm, valid)
  head.ply                  the generic head deformed by the RBF to G_new (4.3)
  normalmap_tangent.png     the detailed head's tangent-space normal map for Mitsuba's normalmap
"""

from __future__ import annotations

import cv2
import numpy as np

from facedetail.formats.atomic import write_json
from facedetail.formats.exr import write_exr
from facedetail.formats.images import linear_to_srgb, write_png
from facedetail.formats.mesh_io import TriMesh, write_ply
from facedetail.formats.recon_format import staged_folder
from facedetail.geometry.surface_maps import view_maps
from facedetail.geometry.tangent_space import (
    encode_tangent_normals,
    world_to_tangent_normal_map,
)
from facedetail.progress import progress
from facedetail.synthesis.composition import detailed_normals_uv
from facedetail.synthesis.synthesizer import Synthesis, Synthesizer, clamp_degradations
from facedetail.synthesis.temporal import weight_jitter


def uv_to_image(uv_map: np.ndarray, valid: np.ndarray, view_uv: np.ndarray,
                view_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample a UV map (T, T, C) at a view's per-pixel UVs (H, W, 2) -> ((H, W, C), (H, W))."""
    T = uv_map.shape[0]
    mx = (view_uv[..., 0] * T - 0.5).astype(np.float32)
    my = (view_uv[..., 1] * T - 0.5).astype(np.float32)
    img = cv2.remap(np.ascontiguousarray(uv_map, np.float32), mx, my, cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT)
    ok = cv2.remap(valid.astype(np.float32), mx, my, cv2.INTER_LINEAR,
                   borderMode=cv2.BORDER_CONSTANT) > 0.999
    return img, ok & view_mask


def _weights_json(synth: Synthesizer, W: np.ndarray) -> dict:
    return {r: {n: float(w) for n, w in zip(synth.p.names, W[i]) if w > 1e-9}
            for i, r in enumerate(synth.regions)}


def write_synthesis(out, synth: Synthesizer, result: Synthesis, recon, capture, *,
                    requested: np.ndarray) -> None:
    """Write one synthesised expression (layout in the module docstring), whole or not at all."""
    generic = synth.p.generic
    neutral_mesh = recon.coarse_mesh(recon.doc["neutral"])
    view = view_maps(neutral_mesh.vertices, generic.faces, generic.uv, capture.cameras["center"])
    ndm_img, ndm_img_valid = uv_to_image(result.ndm_uv, result.valid_uv, view.uv, view.mask)
    normals, nmask = detailed_normals_uv(result.vertices, generic, result.ndm_uv, result.valid_uv)
    head = TriMesh(result.vertices, generic.faces, generic.uv)
    tangent = world_to_tangent_normal_map(normals, head, nmask & result.valid_uv)
    with staged_folder(out) as stage:
        write_exr(stage / "texture_uv.exr", result.texture_uv)
        write_png(stage / "texture_uv.png",
                  np.round(linear_to_srgb(result.texture_uv) * 255).astype(np.uint8))
        write_exr(stage / "ndm_uv.exr", {"ndm": result.ndm_uv,
                                         "valid": result.valid_uv.astype(np.float32)})
        write_exr(stage / "ndm_image.exr", {"ndm": ndm_img,
                                            "valid": ndm_img_valid.astype(np.float32)})
        write_ply(stage / "head.ply", head)
        write_png(stage / "normalmap_tangent.png", encode_tangent_normals(tangent))
        write_json(stage / "synthesis.json", {
            "schema_version": 1,
            "reconstruction": str(recon.root),
            "method": recon.doc["method"],
            "composition": synth.p.composition,
            "prototypes": synth.p.names,
            "weights": _weights_json(synth, result.weights),
            "markers_mm": dict(zip(synth.p.marker_ids, result.markers.tolist())),
            "requested_mm": dict(zip(synth.p.marker_ids, np.asarray(requested).tolist())),
            "clamping": result.clamping,
            "degradations": result.degradations,
        })


def synthesize_sequence(synth: Synthesizer, seq: np.ndarray, temporal: float) -> list[Synthesis]:
    """Frame after frame, each frame's QPs pulled towards the previous frame's weights."""
    results, prev = [], None
    for frame in progress(seq, desc="synthesize sequence", unit="frame"):
        res = synth.synthesize(frame, w_prev=prev, temporal=temporal if prev is not None else 0.0)
        results.append(res)
        prev = res.weights
    return results


def write_sequence(out, synth: Synthesizer, seq: np.ndarray, recon, capture, *,
                   temporal: float) -> dict:
    """Motion-capture enhancement: per frame an NDM and a deformed head, plus the weight jitter
    with and without temporal coherence (the thesis's future work), in sequence.json, whose
    ``degradations`` lists each non-converged QP with its frame and pass ("temporal": the
    frames written; "frame_by_frame": the comparison without coherence)."""
    results = synthesize_sequence(synth, seq, temporal)
    degradations = [{"frame": i, "pass": "temporal", **d}
                    for i, res in enumerate(results) for d in res.degradations]
    plain = []
    for i, f in enumerate(seq):
        clamped, report = synth.range.clamp(f)
        found = clamp_degradations(report)
        plain.append(synth.weights(clamped, degradations=found))
        degradations += [{"frame": i, "pass": "frame_by_frame", **d} for d in found]
    W = np.stack([r.weights for r in results])          # (F, R, m)
    W0 = np.stack(plain)
    summary = {
        "schema_version": 1, "frames": len(seq), "temporal": temporal,
        "composition": synth.p.composition,
        "weight_jitter": {"with_temporal": weight_jitter(W.reshape(len(seq), -1)),
                          "frame_by_frame": weight_jitter(W0.reshape(len(seq), -1))},
        "prototypes": synth.p.names, "regions": synth.regions,
        "weights": W.tolist(),
        "degradations": degradations,
    }
    generic = synth.p.generic
    with staged_folder(out) as stage:
        for i, res in enumerate(results):
            write_exr(stage / f"frame_{i:04d}" / "ndm_uv.exr",
                      {"ndm": res.ndm_uv, "valid": res.valid_uv.astype(np.float32)})
            write_ply(stage / f"frame_{i:04d}" / "head.ply",
                      TriMesh(res.vertices, generic.faces, generic.uv))
        write_json(stage / "sequence.json", summary)
    return summary
