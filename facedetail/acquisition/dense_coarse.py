"""The stereo coarse stage: the markers' RBF head refined by dense stereo from the three views.

Per expression: the RBF head (4.3) is the prior of a plane sweep in the center view (stereo.py)
over the speckle frames where the capture has them (``light.stereo_pattern = "speckle"`` in the
rig), else over the ordinary frames; the head is then fitted to the stereo depth
(dense_fit.py), and, in a second pass, the sweep runs again around the fitted head over a
narrower range, and the fit again. With ``sides`` the left and right views are swept too, each
over the part of the head the center camera sees at a grazing angle and it sees more squarely
(side_mask), and the fit takes all three depth maps. Where the stereo covers less than
``min_coverage`` of the head as the center camera sees it, the result is no head (the caller
falls back to the markers' one and records why): never a head bent towards too few points.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from facedetail.acquisition.dense_fit import DepthView, fit_to_depths
from facedetail.acquisition.stereo import luminance, plane_sweep, view_raster, zbuffer
from facedetail.errors import InputError
from facedetail.formats.capture_format import STEREO_KIND, VIEWS, Capture
from facedetail.formats.mesh_io import vertex_normals
from facedetail.geometry.raster import interpolate

FRAMES = ("auto", "speckle", "plain")
MIN_BASELINE_MM = 1.0


@dataclass(frozen=True)
class SweepPass:
    """One sweep-and-fit pass: offsets ±range_mm in steps of step_mm around the current head,
    NCC windows of ``window`` pixels (at 1024 px; scaled with the image width); run only on
    images at least ``min_scale`` × 1024 px wide (a finer range than the images resolve in
    disparity only finds noise: at 128 px, ±0.3 mm is ±0.08 px). With ``narrow_mm``, each
    pixel sweeps only ±(narrow_mm + motion_gain × how far the markers moved from the neutral
    around it), at most ±range_mm: the prior is as uncertain as the face moved, and a wide
    sweep where it did not only finds wrong matches."""

    range_mm: float
    step_mm: float
    window: int
    min_scale: float = 0.0
    narrow_mm: float | None = None
    motion_gain: float = 1.0


#: Coarse to fine: ±10 mm first (the RBF head is up to ~15 mm off where the jaw drops), then
#: around each fitted head again. Plain frames: the skin's own texture is faint under the sensor
#: noise, so windows are wide (~9 mm at the face); speckle frames: narrow windows keep detail.
#: Measured on the default head (neutral, inner_brow_raiser, surprise, smile; mean distance of
#: the face vertices to the true surface): RBF 0.70 mm; speckle, two passes (±5, ±1 mm) 0.245,
#: these three 0.199; with the left and right views as references too 0.215 at 3× the time.
#: A fourth, ±0.3 mm with 11-px windows (dev head, speckle, 6 expressions: head 0.1584 →
#: 0.1553 mm, UV NDM wrinkles 6.40° → 6.33°; λ = 60 instead of 30 gave 0.152 mm but 6.44°,
#: λ = 10 0.168 mm). Plain frames keep the narrower first sweep: over ±10 mm their faint
#: texture finds wrong matches (neutral 0.37 mm against 0.32 for ±5 mm), so they sweep ±10 mm
#: only as far as the markers moved: ±5 mm plus the motion (default preset, plain frames,
#: stereo_coarse_guided_reshade, 34 expressions, before marker_tracking.grow: head 0.423 ->
#: 0.406 mm, on the 28 its bound was not chosen on 0.389 -> 0.380; UV NDM wrinkles 4.61° either
#: way; jaw_drop 1.04 -> 0.91 mm).
PASSES = {"plain": (SweepPass(10.0, 0.2, 31, narrow_mm=5.0), SweepPass(1.5, 0.1, 31)),
          "speckle": (SweepPass(10.0, 0.4, 15), SweepPass(2.0, 0.1, 15),
                      SweepPass(0.6, 0.05, 15), SweepPass(0.3, 0.03, 11, min_scale=0.5))}


#: λ of the fit (dense_fit): the stereo's noise becomes the coarse head's bumps, and every bump
#: that differs between an expression's head and the neutral's is read as detail by the NDM
#: (plain frames, dev head, 6 expressions: λ = 30 gives a head 0.48 mm from the truth and a UV
#: NDM wrinkle error of 10.45° against 8.63 for no detail; λ = 1000: 0.40 mm and 7.76°)
SMOOTHNESS = {"plain": 1000.0, "speckle": 30.0}


def check_stereo_frames(capture: Capture, frames: str) -> str:
    """The frames the stereo will match ("speckle" or "plain") for the ``stereo_frames``
    parameter; InputError if it names speckle frames the capture lacks."""
    if frames not in FRAMES:
        raise InputError(None, "stereo_frames", f"expected one of {', '.join(FRAMES)}, "
                                                f"got {frames!r}")
    has = capture.has_kind(STEREO_KIND)
    if frames == "speckle" and not has:
        raise InputError(str(capture.root / "capture.json"), "frames",
                         "the stereo was asked to use the speckle frames, but this capture has "
                         "none (render it with light.stereo_pattern = \"speckle\")")
    return "speckle" if (frames == "auto" and has) else ("plain" if frames == "auto" else frames)


def check_baselines(capture: Capture) -> None:
    """The other views must see the center camera's pixels from elsewhere."""
    c0 = capture.cameras["center"].centre_mm
    for v in VIEWS:
        if v != "center" and np.linalg.norm(capture.cameras[v].centre_mm - c0) < MIN_BASELINE_MM:
            raise InputError(str(capture.root / "capture.json"), f"cameras.{v}",
                             f"the {v} camera is within {MIN_BASELINE_MM} mm of the center "
                             "camera: no baseline for dense stereo")


@dataclass
class DenseResult:
    """vertices (V, 3) the refined head, or None (fall back: ``reason`` says why); depth,
    score (H, W) float32 the last sweep; fit_mm the stereo points' distances to the head;
    coverage the share of the head's center-view pixels with a depth; timings (s)."""

    vertices: np.ndarray | None
    depth: np.ndarray
    score: np.ndarray
    coverage: float
    frames: str
    fit_mm: dict = field(default_factory=dict)
    reason: str = ""
    timings: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """The reconstruction.json record of the stage."""
        out = {"stage": "stereo" if self.vertices is not None else "markers",
               "stereo_frames": self.frames, "stereo_coverage": self.coverage,
               "stereo_to_head_mm": self.fit_mm}
        if self.reason:
            out["fallback"] = self.reason
        return out

    def layers(self) -> dict:
        """center.exr layers: the stereo depth (z mm, 0 where none) and its NCC score."""
        return {"stereo_depth": self.depth, "stereo_score": self.score}


STEREO_VIEWS = ("auto", "center", "sides")
#: the cosine below which the center camera sees the head at a grazing angle and a side view
#: that sees it more squarely gets its own depths there (stereo_views = "sides")
SIDE_GRAZE = 0.7
#: what "auto" takes on each kind of frames. Default preset, 34 expressions, stereo_coarse_
#: guided: speckle frames, the head above the chin 0.154 -> 0.129 mm from the truth and the UV
#: NDM wrinkles 4.32° -> 4.28° with the sides; plain frames, the head 0.479 -> 0.442 mm but the
#: NDM 5.56° -> 6.24° (none: 6.86°): their faint texture gives the side depths bumps that
#: differ between an expression's head and the neutral's, and the NDM reads them as detail.
AUTO_VIEWS = {"speckle": "sides", "plain": "center"}


def side_graze(stereo_views: str, frames: str) -> float | None:
    """DenseCoarse's ``sides`` for the ``stereo_views`` parameter on ``frames`` ("speckle" or
    "plain"); InputError if the parameter is unknown."""
    if stereo_views not in STEREO_VIEWS:
        raise InputError(None, "stereo_views", f"expected one of {', '.join(STEREO_VIEWS)}, "
                                               f"got {stereo_views!r}")
    views = AUTO_VIEWS[frames] if stereo_views == "auto" else stereo_views
    return SIDE_GRAZE if views == "sides" else None


def side_mask(vertices: np.ndarray, faces: np.ndarray, cameras: dict, view: str,
              graze: float, raster: tuple | None = None) -> np.ndarray:
    """(H, W) bool of side ``view``: the head (V, 3) where that view sees it more squarely
    than the center camera does and the center sees it at a grazing angle (the cosine of its
    normal with the direction to the center camera below ``graze``). ``raster``: the head's
    view_raster in ``view``, if already made."""
    n = vertex_normals(vertices, faces)

    def facing(cam):
        d = cam.centre_mm - vertices
        return np.einsum("ij,ij->i", n, d) / np.linalg.norm(d, axis=1)
    fc, fv = facing(cameras["center"]), facing(cameras[view])
    flag = ((fv > fc) & (fc < graze)).astype(np.float32)
    fid, bary = raster if raster is not None else view_raster(vertices, faces, cameras[view])
    val, covered = interpolate(fid, bary, faces, flag)
    return covered & (val.reshape(covered.shape) > 0.5)


class DenseCoarse:
    """The stereo coarse stage of one capture (see the module docstring). ``sides``: also
    sweep in the left and right views, each over the part of the head the center camera sees
    at a grazing angle (side_mask with this cosine), and fit to all three depth maps."""

    def __init__(self, capture: Capture, faces: np.ndarray, frames: str,
                 min_coverage: float = 0.3, references: tuple = ("center",),
                 smoothness: float | None = None, sides: float | None = None):
        self.capture, self.faces, self.frames = capture, faces, frames
        self.sides = sides
        if sides is not None:
            references = ("center", *(v for v in VIEWS if v != "center"))
        self.smoothness = SMOOTHNESS[frames] if smoothness is None else float(smoothness)
        self.references = tuple(references)   # the views whose pixels get a depth
        self.min_coverage = float(min_coverage)
        self.scale = capture.cameras["center"].width / 1024.0
        self._checked = False

    def _images(self, expression: str, images: dict) -> dict:
        if self.frames == "speckle":
            return {v: luminance(self.capture.load_image(expression, v, STEREO_KIND))
                    for v in VIEWS}
        return {v: luminance(images[v]) for v in VIEWS}

    def refine(self, expression: str, images: dict, vertices: np.ndarray,
               motion_mm: np.ndarray | None = None) -> DenseResult:
        """The head ``vertices`` (V, 3) (the RBF's) refined to the expression's stereo depth;
        ``images``: view -> (H, W, 3) linear RGB, the ordinary frames; ``motion_mm`` (V,): how
        far the markers moved from the neutral around each vertex (None: the neutral)."""
        if not self._checked:
            check_baselines(self.capture)
            self._checked = True
        cams = self.capture.cameras
        t0 = time.perf_counter()
        lum = self._images(expression, images)
        x = np.asarray(vertices, np.float64)
        timings = {"stereo_s": 0.0, "fit_s": 0.0}
        centre, fit, coverage, zb = None, None, 0.0, {}
        for k, sp in enumerate(p for p in PASSES[self.frames] if self.scale >= p.min_scale):
            t1 = time.perf_counter()
            # each reference view's prior depth; the others' z-buffers (visibility, to 2 mm)
            # from the first head only: the later ones differ from it by far less
            todo = VIEWS if k == 0 else self.references
            raster = {v: view_raster(x, self.faces, cams[v]) for v in todo}
            zb = {**(zb if k else {}),
                  **{v: zbuffer(x, self.faces, cams[v], raster[v]) for v in todo}}
            if k == 0 and self.sides is not None:    # from the first head, as the z-buffers
                sides = {v: side_mask(x, self.faces, cams, v, self.sides, raster[v])
                         for v in self.references if v != "center"}
            limits = {}
            reach = sp.range_mm
            if sp.narrow_mm is not None:
                reach = sp.narrow_mm
                if motion_mm is not None:
                    lim = np.clip(sp.narrow_mm + sp.motion_gain * motion_mm, sp.narrow_mm,
                                  sp.range_mm)
                    for ref in self.references:
                        val, _ = interpolate(*raster[ref], self.faces, lim.astype(np.float32))
                        limits[ref] = val.reshape(zb[ref].shape)
                    reach = float(lim.max())
            del raster
            window = max(int(round(sp.window * self.scale)) | 1, 5)
            offsets = np.arange(-reach, reach + 1e-9, sp.step_mm)
            depths = []
            for ref in self.references:
                seen = np.isfinite(zb[ref])
                if self.sides is not None and ref != "center":
                    seen &= sides[ref]
                sd = plane_sweep(lum, cams, ref, np.where(seen, zb[ref], 0.0), seen,
                                 {v: zb[v] for v in VIEWS if v != ref}, offsets_mm=offsets,
                                 window=window, limit_mm=limits.get(ref))
                depths.append(DepthView(cams[ref], sd.depth, sd.valid, sd.score))
                if ref == "center":
                    centre = sd
                    coverage = float(sd.valid.sum() / max(seen.sum(), 1))
            t2 = time.perf_counter()
            timings["stereo_s"] += t2 - t1
            if coverage < self.min_coverage:
                reason = (f"stereo covered {coverage:.0%} of the head in the center view "
                          f"(pass {k + 1}; at least {self.min_coverage:.0%} needed): coarse "
                          "head from the markers only")
                return DenseResult(None, centre.depth, centre.score, coverage, self.frames,
                                   reason=reason, timings=timings)
            fit = fit_to_depths(x, self.faces, depths, smoothness=self.smoothness,
                                stride=max(int(round(2 * self.scale)), 1))
            x = fit.vertices
            timings["fit_s"] += time.perf_counter() - t2
        timings["stereo_load_s"] = time.perf_counter() - t0 - timings["stereo_s"] \
            - timings["fit_s"]
        return DenseResult(x, centre.depth, centre.score, coverage, self.frames, fit.stats(),
                           timings=timings)
