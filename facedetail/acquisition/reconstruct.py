"""Thesis Chapter 3 on a capture: markers, triangulation, coarse geometry, normals, NDMs.

reconstruct(capture, params, out) reads only the capture (frames, calibration, generic head and
its template annotations) and writes a RECON folder (see recon_format). Per expression:

1. markers found in the left and right views and identified in 3D (marker_tracking), thesis 3.1;
2. the generic head deformed to the triangulated markers by the RBF of 4.3 (coarse geometry),
   which also maps the center image into the head's UV space;
3. normals from the center image by the chosen method (``thesis`` is Eq. (1)-(2) exactly), with
   the regions the thesis skips (template brows, lips, eyes, and the detected markers) masked out;
4. NDM = NM_exp − NM_neu (3.3): in the neutral's center image after Beier–Neely alignment driven
   by the markers, and in UV space (aligned by the shared UV layout); then the adaptive Gaussian
   filter of 3.4.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from facedetail.acquisition.adaptive_filter import adaptive_gaussian, wrinkle_mask
from facedetail.acquisition.albedo_ratio import divide_fine_albedo, fine_albedo
from facedetail.acquisition.dense_alignment import texture_flow, warp_by_flow
from facedetail.acquisition.dense_coarse import DenseCoarse, check_stereo_frames, side_graze
from facedetail.acquisition.marker_detection import detect_markers
from facedetail.acquisition.marker_tracking import StereoMarkers, identify_stereo
from facedetail.acquisition.methods import albedo, alignment, coarse_stage, normal_method
from facedetail.acquisition.methods import check_method as _check_registered
from facedetail.acquisition.ndm import normal_difference_map
from facedetail.acquisition.normal_methods import (
    DEPTH_FALLBACK,
    DEPTH_NORMALS,
    NORMAL_METHODS,
    depth_fallback,
)
from facedetail.acquisition.normals_guided import depth_detail_px
from facedetail.acquisition.warp import marker_alignment_map, warp_image
from facedetail.errors import InputError
from facedetail.formats.capture_format import REGION_CODES, Capture
from facedetail.formats.exr import write_exr
from facedetail.formats.images import read_png
from facedetail.formats.mesh_io import TriMesh, read_ply, write_ply
from facedetail.formats.recon_format import (
    file_hash,
    staged_folder,
    write_reconstruction_json,
)
from facedetail.geometry.surface_maps import (
    ViewMaps,
    sample_view_into_uv,
    uv_attribute,
    uv_texel_grid,
    view_maps,
)
from facedetail.geometry.vectors import lengths, unit
from facedetail.heap import release_freed_memory
from facedetail.progress import progress
from facedetail.synthesis.rbf import DEFORMATIONS, RBFDeformer, deform

SKIPPED_REGIONS = ("brow", "lip", "eye", "marker")


@dataclass
class ReconParams:
    """Parameters of a reconstruction (all recorded in reconstruction.json)."""

    method: str = "thesis"
    uv_size: int = 512
    image_kind: str = "png"           # what a camera delivers: 8-bit sRGB
    epipolar_px: float = 2.0          # stereo candidate gate (at 1024 px; scaled with width)
    max_marker_distance_mm: float = 6.0  # final identification gate, after prediction
    min_markers: int = 4
    marker_skip_dilate_px: int = 3    # at 1024 px; scaled with width
    filter_small: int = 3             # 3.4: Gaussian mask size around wrinkles
    filter_large: int = 9             # 3.4: elsewhere
    filter: bool = True
    prototypes_only: bool = False     # skip the capture's held-out expressions
    # the stereo coarse stage (methods stereo_*): which frames it matches — "auto" (the
    # speckle frames where the capture has them, else the ordinary ones), "speckle", "plain"
    stereo_frames: str = "auto"
    stereo_min_coverage: float = 0.3  # least share of the face the stereo must cover
    # "sides": the left and right views also get depths where the center camera sees the head
    # at a grazing angle (dense_coarse.side_mask); "center": the center view's alone; "auto":
    # sides on the speckle frames, center on the ordinary ones (dense_coarse.AUTO_VIEWS)
    stereo_views: str = "auto"
    # how the head the stereo stage starts from is moved onto the markers (rbf.DEFORMATIONS),
    # whose placement of the skin between the markers it keeps (dense_fit.py moves vertices
    # along their normals only): "exp64" the thesis's RBF (the markers' head itself),
    # "gauss16" its local kernel, "rigid_gauss16" the neutral's similarity and the robust rigid
    # motion from it, then gauss16 kernels alone (docs/design.md §5)
    stereo_prior_rbf: str = "rigid_gauss16"


@dataclass
class ExpressionResult:
    markers: StereoMarkers
    coarse: np.ndarray | None         # (V, 3) deformed generic head
    view: ViewMaps | None             # the coarse head in the center camera
    normals: np.ndarray               # (H, W, 3) world
    valid: np.ndarray                 # (H, W)
    center_px: np.ndarray             # (M, 2) markers projected into the center view
    uv_normals: np.ndarray            # (T, T, 3)
    uv_texture: np.ndarray            # (T, T, 3)
    uv_valid: np.ndarray              # (T, T)
    timings: dict = field(default_factory=dict)
    shared: dict = field(default_factory=dict)  # the expression's, common to every method
    method: str = ""                  # whose result this is


@dataclass
class Front:
    """One expression's steps 1-2 and the inputs of step 3, shared by every normal method."""

    images: dict                      # "center" -> (H, W, 3) linear RGB (the others are done with)
    markers: StereoMarkers
    coarse: np.ndarray                # (V, 3) deformed generic head
    view: ViewMaps                    # the coarse head in the center camera
    center_px: np.ndarray             # (M, 2) markers projected into the center view
    mask: np.ndarray                  # (H, W) the head, less the regions the thesis skips
    light_cam: np.ndarray             # (H, W, 3) unit direction to the light, camera frame
    coarse_normals_cam: np.ndarray    # (H, W, 3) the coarse head's normals, camera frame
    texel_pos: np.ndarray             # (T, T, 3) the coarse head at each UV texel
    texel_mask: np.ndarray            # (T, T)
    uv_texture: np.ndarray            # (T, T, 3) the center image in UV space
    timings: dict = field(default_factory=dict)
    shared: dict = field(default_factory=dict)  # what the methods' results share (see ndms)
    expression: str = ""              # whose front this is
    normals: dict = field(default_factory=dict)  # normal method -> its estimate, done once


def check_image(img: np.ndarray, where: str) -> None:
    """Reject images no method can use: NaN/inf, or all black."""
    if not np.isfinite(img).all():
        raise InputError(where, None, "image contains NaN or infinite values")
    if float(img.max()) <= 0.0:
        raise InputError(where, None, "image is all black (is the light on? is the exposure 0?)")


def check_light(capture: Capture, head_centre: np.ndarray) -> None:
    """The light must be in front of the face, on the cameras' side of the head."""
    cam = capture.cameras["center"]
    to_cam = cam.centre_mm - head_centre
    lt = capture.light
    to_light = -lt.direction if lt.type == "directional" else lt.position_mm - head_centre
    if float(np.dot(to_cam, to_light)) <= 0:
        raise InputError(str(capture.root / "capture.json"), "light.position_mm",
                         "the light is behind the head as seen from the center camera; the "
                         "method needs the face lit from the cameras' side")


def _template_labels(capture: Capture) -> np.ndarray | None:
    rel = capture.extra.get("generic_head_labels")
    if not rel:
        return None
    labels = read_png(capture.root / rel)
    if labels.ndim != 2:
        raise InputError(str(capture.root / rel), None, "expected a one-channel label image")
    return labels


def skip_mask(view: ViewMaps, labels_uv: np.ndarray | None, marker_px: np.ndarray,
              marker_radius_px: float) -> np.ndarray:
    """(H, W) bool: pixels the thesis skips — template brows, lips, eyes — and the markers."""
    skip = np.zeros(view.mask.shape, bool)
    if labels_uv is not None:
        T = labels_uv.shape[0]
        j = np.clip((view.uv[..., 0] * T).astype(int), 0, T - 1)
        i = np.clip((view.uv[..., 1] * T).astype(int), 0, T - 1)
        codes = [REGION_CODES[r] for r in SKIPPED_REGIONS]
        skip |= np.isin(labels_uv[i, j], codes) & view.mask
    disc = np.zeros(view.mask.shape, np.uint8)
    for x, y in marker_px:
        cv2.circle(disc, (int(round(x)), int(round(y))), int(np.ceil(marker_radius_px)), 1, -1)
    return skip | disc.astype(bool)


def check_method(name: str) -> str:
    """``name`` if it is a registered method (methods.METHODS), else InputError on --method."""
    return _check_registered(name)


def light_dirs_camera(capture: Capture, view: ViewMaps) -> np.ndarray:
    """Per-pixel unit direction towards the light, in the center camera's frame, (H, W, 3)."""
    R = capture.cameras["center"].R_w2c
    L = capture.light.direction_to_light(view.position.reshape(-1, 3)) @ R.T
    return L.reshape(view.position.shape).astype(np.float32)


class Reconstructor:
    """Holds what every expression shares: the generic head, its UV grid, the template labels.

    A harness may subclass it to replace one step (validation's attribution and oracle), and
    name normal methods of its own in ``extra_methods`` (estimated by its ``estimate_normals``).
    """

    extra_methods: tuple[str, ...] = ()

    def __init__(self, capture: Capture, params: ReconParams):
        self.check_method(params.method)
        self.capture, self.params = capture, params
        self.generic = read_ply(capture.root / capture.generic_head)
        if self.generic.uv is None:
            raise InputError(str(capture.root / capture.generic_head), None,
                             "the generic head needs per-vertex UVs")
        self.marker_vertices = capture.markers.vertex_indices
        self.generic_markers = self.generic.vertices[self.marker_vertices]
        self.grid = uv_texel_grid(self.generic.uv, self.generic.faces, params.uv_size)
        self.labels = _template_labels(capture)
        width = capture.cameras["center"].width
        self.scale = width / 1024.0
        check_light(capture, self.generic.vertices.mean(axis=0))
        self._fine_albedo: dict = {}     # coarse stage -> the neutral's fine albedo
        if params.stereo_prior_rbf not in DEFORMATIONS:
            raise InputError(None, "stereo_prior_rbf", f"expected one of "
                                                       f"{', '.join(DEFORMATIONS)}, "
                                                       f"got {params.stereo_prior_rbf!r}")
        frames = check_stereo_frames(capture, params.stereo_frames)
        self.dense = DenseCoarse(capture, self.generic.faces, frames, params.stereo_min_coverage,
                                 sides=side_graze(params.stereo_views, frames))

    def extra_center_layers(self, res: ExpressionResult, method: str) -> dict:
        """Layers a subclass adds to ``method``'s center.exr (none here)."""
        return {}

    def check_method(self, name: str) -> str:
        """``name`` if this reconstructor can estimate normals by it, else InputError."""
        return name if name in self.extra_methods else check_method(name)

    def markers(self, expression: str, images: dict, prior: np.ndarray | None) -> StereoMarkers:
        cap, p = self.capture, self.params
        colour = cap.markers.colour_linear
        det = {v: detect_markers(images[v], colour) for v in ("left", "right")}
        sm = identify_stereo(det["left"], det["right"], cap.cameras["left"], cap.cameras["right"],
                             self.generic_markers if prior is None else prior,
                             align=prior is None,
                             epipolar_px=max(p.epipolar_px * self.scale, 0.75),
                             max_distance_mm=p.max_marker_distance_mm)
        n = int(sm.found.sum())
        if n < p.min_markers:
            raise InputError(str(cap.frame_path(expression, "left", p.image_kind)), None,
                             f"expression {expression!r}: only {n} markers were found in both "
                             f"left and right views; at least {p.min_markers} are needed")
        return sm

    # The steps of one expression. Each is a method so that a harness can rerun the pipeline
    # with one input replaced (validation's error attribution); the method itself only ever
    # reads the capture.

    def load_images(self, expression: str) -> dict[str, np.ndarray]:
        """The three views as linear RGB (H, W, 3), checked."""
        cap, p = self.capture, self.params
        images = {}
        for v in ("left", "right", "center"):
            images[v] = cap.load_image(expression, v, p.image_kind)
            check_image(images[v], str(cap.frame_path(expression, v, p.image_kind)))
        return images

    def deformed_generic(self, sm: StereoMarkers, phi: str = "exp64",
                         neutral_mm: np.ndarray | None = None) -> np.ndarray:
        """The generic head deformed to the triangulated markers by the RBF of 4.3 (with the
        thesis's kernel, or rbf.py's ``phi``: one of rbf.DEFORMATIONS, which for
        "rigid_gauss16" moves from the neutral's markers ``neutral_mm`` (M, 3)), (V, 3)."""
        f = sm.found
        return deform(self.generic.vertices, self.generic_markers[f], sm.positions_mm[f], phi,
                      None if neutral_mm is None else neutral_mm[f])

    def stereo_prior(self, sm: StereoMarkers, deformed: np.ndarray,
                     neutral_mm: np.ndarray | None = None) -> np.ndarray:
        """The head the stereo stage refines (V, 3): the markers' head ``deformed``, or the
        generic head deformed by the RBF with ReconParams.stereo_prior_rbf (``neutral_mm``
        (M, 3): the neutral's markers; None on the neutral itself)."""
        phi = self.params.stereo_prior_rbf
        return deformed if phi == "exp64" else self.deformed_generic(sm, phi, neutral_mm)

    def marker_motion(self, sm: StereoMarkers, neutral_mm: np.ndarray,
                      vertices: np.ndarray) -> np.ndarray:
        """(V,) mm how far the markers moved from the neutral's ``neutral_mm`` (M, 3) around
        each vertex of the head ``vertices`` (V, 3): the length of the local RBF (gauss16)
        interpolating the found markers' motion."""
        f = sm.found
        return np.linalg.norm(RBFDeformer(vertices[self.marker_vertices[f]],
                                          sm.positions_mm[f] - neutral_mm[f],
                                          phi="gauss16")(vertices), axis=1)

    def coarse_geometry(self, expression: str, deformed: np.ndarray) -> TriMesh:
        """The surface the normals are recovered against: the deformed generic head."""
        return TriMesh(deformed, self.generic.faces, self.generic.uv)

    def _grid(self, mesh: TriMesh):
        if mesh.faces is self.generic.faces:
            return self.grid
        return uv_texel_grid(mesh.uv, mesh.faces, self.params.uv_size)

    def front(self, expression: str, prior: np.ndarray | None) -> Front:
        """Steps 1-2 and what step 3 needs, the same for every normal-recovery method (the
        thesis's coarse stage, from the markers)."""
        return self.fronts(expression, prior, ("markers",))["markers"]

    def fronts(self, expression: str, prior: np.ndarray | None, stages) -> dict[str, Front]:
        """Steps 1-2 of one expression for each coarse stage in ``stages`` (methods.COARSE_
        STAGES), sharing its images and markers: stage -> Front. The stereo stage starts from
        the markers' head; where it cannot be trusted (too little of the face covered) its
        front is the markers' one, with the reason in its ``shared["coarse"]``."""
        t0 = time.perf_counter()
        images = self.load_images(expression)
        t1 = time.perf_counter()
        sm = self.markers(expression, images, prior)
        t2 = time.perf_counter()
        deformed = self.deformed_generic(sm)
        times = {"load_s": t1 - t0, "markers_s": t2 - t1}
        out = {"markers": self._front(expression, images, sm, deformed, times, t2)}
        if "stereo" in stages:
            t3 = time.perf_counter()
            neutral = expression == self.capture.neutral
            start = self.stereo_prior(sm, deformed, prior)
            dense = self.dense.refine(expression, images, start,
                                      None if neutral or prior is None
                                      else self.marker_motion(sm, prior, start))
            t4 = time.perf_counter()
            times = {**times, **dense.timings}
            if dense.vertices is None:
                out["stereo"] = replace(out["markers"], shared={**out["markers"].shared})
            else:
                out["stereo"] = self._front(expression, images, sm, dense.vertices, times, t4)
            out["stereo"].shared["coarse"] = dense.summary()
            out["stereo"].shared["stereo_layers"] = dense.layers()
            out["stereo"].timings["stereo_total_s"] = t4 - t3
        out["markers"].shared["coarse"] = {"stage": "markers"}
        return out

    def _front(self, expression: str, images: dict, sm: StereoMarkers, vertices: np.ndarray,
               times: dict, t_start: float) -> Front:
        """A Front on the coarse head ``vertices`` (V, 3) of the generic head's topology."""
        cap, p = self.capture, self.params
        mesh = self.coarse_geometry(expression, vertices)
        cam = cap.cameras["center"]
        view = view_maps(mesh.vertices, mesh.faces, mesh.uv, cam)
        center_px = cam.project(np.where(sm.found[:, None], sm.positions_mm,
                                         vertices[self.marker_vertices]))
        radius = 0.5 * cap.markers.diameter_mm * cam.K[0, 0] / np.median(view.depth[view.mask]) \
            + p.marker_skip_dilate_px * self.scale
        skip = skip_mask(view, self.labels, center_px, radius)
        n_coarse_cam = (view.normal.reshape(-1, 3) @ cam.R_w2c.T).reshape(view.normal.shape)
        texel_pos, texel_mask = uv_attribute(mesh.vertices, mesh.faces, self._grid(mesh))
        uv_tex, _ = sample_view_into_uv(images["center"], view.mask, cam, view, texel_pos,
                                        texel_mask)
        t3 = time.perf_counter()
        mask = view.mask & ~skip
        return Front({"center": images["center"]}, sm, mesh.vertices, view, center_px, mask,
                     light_dirs_camera(cap, view), n_coarse_cam.astype(np.float32),
                     texel_pos, texel_mask, uv_tex,
                     {**times, "coarse_geometry_s": t3 - t_start}, {"mask": mask}, expression)

    def recover(self, front: Front, method: str | None = None) -> ExpressionResult:
        """Step 3 with ``method`` (default: the params' method): normals from the center image
        inside the front's mask, and their samples in UV space."""
        method = self.check_method(method or self.params.method)
        cam = self.capture.cameras["center"]
        t3 = time.perf_counter()
        key = method if method in self.extra_methods else (_normals_run(front, method),
                                                           albedo(method))
        if key not in front.normals:     # methods that differ only after step 3 share it
            n_cam, valid = self.estimate_normals(front, method)
            front.normals[key] = ((n_cam.reshape(-1, 3) @ cam.R_w2c).reshape(n_cam.shape)
                                  .astype(np.float32), valid & front.mask)
        normals, valid = front.normals[key]
        t4 = time.perf_counter()
        uv_n, uv_valid = sample_view_into_uv(normals, valid, cam, front.view, front.texel_pos,
                                             front.texel_mask)
        uv_n = unit(uv_n)
        t5 = time.perf_counter()
        timings = {**front.timings, "normals_s": t4 - t3, "uv_mapping_s": t5 - t4}
        return ExpressionResult(front.markers, front.coarse, front.view, normals, valid,
                                front.center_px, uv_n, front.uv_texture,
                                uv_valid & front.texel_mask, timings, front.shared, method)

    def estimate_normals(self, front: Front, method: str) -> tuple[np.ndarray, np.ndarray]:
        """Step 3's estimate: camera-frame normals (H, W, 3) and their valid mask (H, W) from
        the front's center image, by the registered ``method``."""
        image = front.images["center"]
        if albedo(method) == "neutral":
            image = divide_fine_albedo(image, front.view, *self.neutral_fine_albedo(front, method))
        name, extra = _normals_run(front, method), {}
        if name in DEPTH_NORMALS:                       # the stereo's depths over the head
            extra["depth"] = depth_detail_px(front.shared["stereo_layers"]["stereo_depth"],
                                             front.view.depth,
                                             self.capture.cameras["center"].K[0, 0])
        return NORMAL_METHODS[name](image, front.light_cam, front.mask,
                                    front.coarse_normals_cam, **extra)

    def neutral_fine_albedo(self, front: Front, method: str):
        """The fine albedo (albedo_ratio.fine_albedo) of the neutral on ``method``'s coarse
        stage: computed from the neutral's front, which every reconstruction does first."""
        stage = coarse_stage(method)
        if stage not in self._fine_albedo:
            if front.expression != self.capture.neutral:
                raise InputError(None, "--method", f"{method} needs the neutral's front first "
                                                   f"(reconstruct {self.capture.neutral!r})")
            self._fine_albedo[stage] = fine_albedo(
                front.images["center"], front.view, self.capture.cameras["center"],
                front.coarse, self.generic.faces, self.generic.uv, self.capture.light)
        return self._fine_albedo[stage]

    def expression(self, expression: str, prior: np.ndarray | None,
                   method: str | None = None) -> ExpressionResult:
        """Steps 1-3 of one expression (``method``: default the params' method)."""
        return self.recover(self.front(expression, prior), method)

    def results(self, expressions: list[str], methods: list[str]):
        """Steps 1-3 of the neutral, then of each of ``expressions`` (the neutral is not
        repeated), each expression's front done once for every method. Yields (expression,
        k, its ExpressionResult with ``methods[k]``, the neutral's with it), one method at a
        time; the NDMs (``ndms``) are the caller's."""
        neutral = self.capture.neutral
        stages = sorted({coarse_stage(m) for m in methods} | {"markers"},
                        key=("markers", "stereo").index)
        fronts = self.fronts(neutral, None, stages)
        front = fronts["markers"]
        # track from the neutral; where it lacks a marker, its coarse head says where it is
        prior = np.where(front.markers.found[:, None], front.markers.positions_mm,
                         front.coarse[self.marker_vertices])
        neu = [self.recover(fronts[coarse_stage(m)], m) for m in methods]
        del front, fronts
        for k in range(len(methods)):
            yield neutral, k, neu[k], neu[k]
        # later NDMs need only the neutral's normals, masks and markers: its view maps and
        # coarse head (~90 MB at 1024²) go
        neu = [replace(r, view=None, coarse=None) for r in neu]
        for e in expressions:
            if e == neutral:
                continue
            release_freed_memory()       # an expression's temporaries must not pile up
            fronts = self.fronts(e, prior, stages)
            for k, m in enumerate(methods):
                yield e, k, self.recover(fronts[coarse_stage(m)], m), neu[k]
            del fronts

    def align_to_neutral(self, res: ExpressionResult, neu: ExpressionResult):
        """Beier–Neely warp of an expression's normals onto the neutral's center image (3.3)."""
        # The map depends on the markers only, so the methods of one expression share it:
        # computed once over the neutral's mask (every method's valid pixels lie inside it,
        # and each pixel's value does not depend on the others), then cut to where this
        # method's neutral has normals, since the NDM exists nowhere else.
        if "beier_neely_map" not in res.shared:
            res.shared["beier_neely_map"] = marker_alignment_map(
                self.capture.markers.ids, res.center_px, res.markers.found, neu.center_px,
                neu.markers.found, res.normals.shape[:2], where=neu.shared.get("mask", neu.valid))
        if res.shared["beier_neely_map"] is None:
            return res.normals, res.valid
        mx, my = (np.where(neu.valid, m, np.float32(-1)) for m in res.shared["beier_neely_map"])
        warped, ok = warp_image(res.normals, mx, my, res.valid)
        warped = unit(warped)
        return warped.astype(np.float32), ok

    def ndms(self, res: ExpressionResult, neu: ExpressionResult):
        """3.3 + 3.4: the NDM in the neutral's center image (after Beier–Neely alignment) and in
        UV space, each filtered. Returns (ndm_img, valid_img, ndm_uv, valid_uv)."""
        aligned, ok = (res.normals, res.valid) if res is neu else self.align_to_neutral(res, neu)
        ndm_img, ndm_img_valid = normal_difference_map(aligned, ok, neu.normals, neu.valid)
        uv_n, uv_ok = res.uv_normals, res.uv_valid
        if alignment(res.method) == "flow" and res is not neu:
            flow = texture_flow(neu.uv_texture, neu.uv_valid, res.uv_texture, res.uv_valid)
            uv_n, uv_ok = warp_by_flow(uv_n, uv_ok, flow)
            uv_n = unit(uv_n)
        ndm_uv, ndm_uv_valid = normal_difference_map(uv_n, uv_ok, neu.uv_normals, neu.uv_valid)
        return (self.filtered(ndm_img, ndm_img_valid), ndm_img_valid,
                self.filtered(ndm_uv, ndm_uv_valid), ndm_uv_valid)

    def filtered(self, ndm: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """3.4: adaptive Gaussian, 3×3 on the wrinkles (ridges of |NDM|), larger elsewhere."""
        p = self.params
        if not p.filter:
            return ndm
        wr = wrinkle_mask(lengths(ndm), valid)
        return adaptive_gaussian(ndm, valid, wr, small=p.filter_small, large=p.filter_large)


def make_reconstructor(capture: Capture, params: ReconParams,
                       factory: str | None = None) -> Reconstructor:
    """A Reconstructor of ``params``, or the one ``factory`` ("package.module:callable", called
    with (capture, params)) builds: how a harness runs its own steps in the worker processes
    of facedetail.acquisition.reconstruct_workers without facedetail importing it."""
    if not factory:
        return Reconstructor(capture, params)
    import importlib

    module, _, name = factory.partition(":")
    try:
        build = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise InputError(None, "reconstructor", f"expected 'module:callable', got {factory!r} "
                                                f"({exc})") from None
    return build(capture, params)


def expression_order(capture: Capture, params: ReconParams) -> list[str]:
    """The expressions a reconstruction covers, the neutral first."""
    held_out = set(capture.held_out)
    return [capture.neutral] + [e for e in capture.all_expressions if e != capture.neutral
                                and not (params.prototypes_only and e in held_out)]


def _same_but_method(params: list[ReconParams]) -> None:
    base = asdict(params[0]) | {"method": None}
    if any(asdict(p) | {"method": None} != base for p in params[1:]):
        raise ValueError("reconstruct_into: the parameters may differ only in their method")


def _stereo_frames(shared: dict) -> str | None:
    """The frames a front's stereo matched ("speckle", "plain"), None without a stereo stage."""
    return shared.get("coarse", {}).get("stereo_frames")


def _normals_run(front: Front, method: str) -> str:
    """The normal method that runs for ``method`` on ``front``: its own, or DEPTH_FALLBACK
    (normal_methods.depth_fallback), so that a fallback shares that method's normals."""
    name = normal_method(method)
    return DEPTH_FALLBACK if depth_fallback(name, _stereo_frames(front.shared)) else name


def write_expression(folder: Path, capture: Capture, generic: TriMesh, res: ExpressionResult,
                     ndms: tuple, extra_center: dict | None = None) -> dict:
    """One expression's files in a RECON folder; returns its reconstruction.json entry.
    ``extra_center``: more float32 layers for center.exr (Reconstructor.extra_center_layers)."""
    ndm_img, ndm_img_valid, ndm_uv, ndm_uv_valid = ndms
    write_exr(folder / "center.exr", {"normal": res.normals,
                                      "valid": res.valid.astype(np.float32),
                                      "ndm": ndm_img,
                                      "ndm_valid": ndm_img_valid.astype(np.float32),
                                      **res.shared.get("stereo_layers", {}),
                                      **(extra_center or {})})
    write_exr(folder / "uv.exr", {"normal": res.uv_normals,
                                  "valid": res.uv_valid.astype(np.float32),
                                  "ndm": ndm_uv,
                                  "ndm_valid": ndm_uv_valid.astype(np.float32),
                                  "texture": res.uv_texture})
    write_ply(folder / "coarse.ply", TriMesh(res.coarse, generic.faces, generic.uv))
    sm, ids, e = res.markers, capture.markers.ids, folder.name
    ran_instead = depth_fallback(normal_method(res.method), _stereo_frames(res.shared))
    return {
        "markers": {
            "positions_mm": {m: (sm.positions_mm[i].tolist() if sm.found[i] else None)
                             for i, m in enumerate(ids)},
            "status": dict(zip(ids, sm.status)),
            "reprojection_px": {m: float(sm.residual_px[i])
                                for i, m in enumerate(ids) if sm.found[i]},
        },
        "coarse": res.shared.get("coarse", {"stage": "markers"}),
        "degradations": [f"marker {m} {s}" for m, s in zip(ids, sm.status) if s != "ok"]
        + ([res.shared["coarse"]["fallback"]] if "fallback" in res.shared.get("coarse", {})
           else [])
        + ([ran_instead] if ran_instead else []),
        "valid_pixels": int(res.valid.sum()),
        "timings": res.timings,
        "files": {"center": f"{e}/center.exr", "uv": f"{e}/uv.exr", "coarse": f"{e}/coarse.ply"},
    }


def reconstruct_into(capture: Capture, params: list[ReconParams], stages: list[Path],
                     expressions: list[str] | None = None, on_expression=None,
                     show_progress: bool = True,
                     reconstructor: Reconstructor | None = None) -> list[dict]:
    """Thesis Ch. 3 with several normal methods at once: each expression's steps 1-2 (markers,
    coarse head, view maps) are done once and shared by every method; each method's step 3-4
    output goes to its own folder ``stages[k]`` (``params[k]``, which may differ only in the
    method). ``expressions``: only these are written (default: all; the neutral is always
    computed, every NDM needs it). ``on_expression(e, entries)`` is called after each written
    expression; ``show_progress``: a progress bar over the expressions; ``reconstructor``: the
    Reconstructor to run (default one of ``params[0]``; a harness passes one with a step
    replaced). Returns, per method, {expression: reconstruction.json entry}."""
    _same_but_method(params)
    rec = reconstructor or Reconstructor(capture, params[0])
    order = expression_order(capture, params[0])
    todo = set(order if expressions is None else expressions)
    run = [e for e in order if e in todo or e == capture.neutral]
    entries: list[dict] = [{} for _ in params]
    names = ", ".join(p.method for p in params)
    bar = progress(desc=f"reconstruct [{names}]", total=len(run), unit="expr",
                   disable=not show_progress)
    done: dict = {}
    for e, k, res, neu in rec.results(run, [p.method for p in params]):
        t0 = time.perf_counter()
        ndms = rec.ndms(res, neu)
        res.timings["ndm_s"] = time.perf_counter() - t0
        if e in todo:
            entries[k][e] = done[params[k].method] = write_expression(
                Path(stages[k]) / e, capture, rec.generic, res, ndms,
                rec.extra_center_layers(res, params[k].method))
        del res, ndms
        if k == len(params) - 1:             # the expression's last method
            if done and on_expression is not None:
                on_expression(e, done)
            done = {}
            bar.update(1)
    bar.close()
    return entries


def recon_doc(capture: Capture, params: ReconParams, entries: dict, total_s: float) -> dict:
    """reconstruction.json of one method, the expressions in the order they are done."""
    exprs = [e for e in expression_order(capture, params) if e in entries]
    return {
        "method": params.method,
        "parameters": asdict(params),
        "dataset": {"path": str(Path(capture.root).absolute()),
                    "capture_hash": file_hash(capture.root / "capture.json")},
        "neutral": capture.neutral,
        "held_out": sorted(set(capture.held_out) & set(exprs)),
        "marker_ids": list(capture.markers.ids),
        "expression_order": exprs,
        "expressions": {e: entries[e] for e in exprs},
        "timings": {"total_s": total_s},
    }


def reconstruct(capture: Capture, params: ReconParams, out: str | Path) -> dict:
    """Run thesis Ch. 3 with ``params.method`` on every expression; write RECON to ``out``."""
    t_start = time.perf_counter()
    with staged_folder(out) as stage:
        entries, = reconstruct_into(capture, [params], [stage])
        doc = recon_doc(capture, params, entries, time.perf_counter() - t_start)
        write_reconstruction_json(stage, doc)
    return doc
