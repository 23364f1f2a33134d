"""Scores a reconstruction (and syntheses) against a synthetic dataset's truth.

Metric names (flat, dotted; a method's name is one segment, so the report can put methods side
by side; ``none`` and ``oracle_normals`` are columns like the methods, see
validation.scoring.comparison):

  markers.triangulation_error_mm.{rms,max,mean,median,count,missing}
  markers.reprojection_px.{mean,median,max}
  normals.<method>.<region>.angular_error_deg.<stat>      center view, all expressions pooled
  normals.<method>.coverage                               share of the skin pixels it covers
  ndm_uv.<method>.<region>.angular_error_deg.<stat>       UV space, expressions but the neutral
  ndm_uv.<method>.band.{coarse,wrinkle}.angular_error_deg.<stat>
  ndm_uv.<method>.expression.<expr>.wrinkle.angular_error_deg.median
  ndm_uv.<method>.coverage, ndm_uv.none.compared_share    own share / the share all cover
  ndm_image.<method>.{skin,wrinkle}.angular_error_deg.<stat>   neutral's image
  (validation.scoring.image_ndm) alignment.{marker_beier_neely,none}[.moving].px.<stat>  the image
  alignment's error, pixels
  relight_detail.<method>.{skin,wrinkle}.{psnr_db,nmse}   validation.scoring.center_view
  relight.<method>.{psnr_db,nmse,ssim,ciede2000,coverage}, relight.<method>.wrinkle.{psnr_db,nmse}
  synthesis_{held_out,loo}.<method>...                    as ndm_uv, plus markers/geometry/texture
  synthesis_{held_out,loo}.<method>.detailed.{skin,wrinkle}.angular_error_deg.<stat>  the
      synthesised head with its detail map against the true detailed normals (none: the head
      alone)
  composition.<name>.relight.<method>.{psnr_db,nmse,coverage}[.wrinkle...], and
  composition.<name>.synthesis_held_out.<method>.detailed...  the same with the detail maps of
      a composition beside the thesis's (facedetail.synthesis.composition)
  detail_captured.<method>.<stage>.<region>               validation.report.headline
  geometry.coarse_to_true_mm.{mean,rms,p90,max}            deformed generic head vs true mesh
  geometry.coarse_to_true_mm.{above_chin,below_chin}.<stat>  the same split at the chin
      (face_parts: below it, under the jaw and down the neck, the projector does not light)

Every metric that compares methods is taken on the pixels or texels that all compared columns
cover (like for like). <region> is ``skin`` (the truth's skin label), ``wrinkle`` (where the
true detailed and wrinkle-free normals differ by more than 2°, inside the skin), or
``region.<sub-region>`` (the 8 synthesis sub-regions). The NDM error is the angle between
(true neutral normal + estimated NDM) and the true expression normal. The method ``none`` (an
NDM of zeros: no details at all) is scored beside the real ones as the reference every method
must beat, and ``oracle_normals`` (validation.scoring.oracle) as what the pipeline can reach.
"""

from __future__ import annotations

import hashlib
import os
import threading
from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

from facedetail.errors import InputError
from facedetail.formats.capture_format import Capture
from facedetail.formats.recon_format import Reconstruction
from facedetail.geometry.vectors import unit
from facedetail.synthesis.regions import REGIONS, region_labels
from synthetic_capture.truth_format import Truth
from validation.scoring.comparison import NONE, common_valid, coverage, share
from validation.scoring.metrics_geometry import SurfaceDistance, mesh_distance_mm, point_errors_mm
from validation.scoring.metrics_normals import (
    angular_error_deg,
    angular_stats,
    ndm_angular_error_deg,
    ndm_band_errors_deg,
    split_by_scale,
)
from validation.scoring.metrics_stats import summary_stats

WRINKLE_THRESHOLD_DEG = 2.0
BAND_SIGMA_UV = 0.006  # σ of the coarse band, as a fraction of the UV map's side


def ordered_map(fn, items, workers: int | None = None):
    """``map(fn, items)`` on a thread pool (default: one thread per core), results in order.
    For per-expression scoring: numpy, SciPy's KD-trees and OpenCV work outside the interpreter
    lock, so the threads share the cores."""
    items = list(items)
    workers = min(workers or os.cpu_count() or 1, len(items))
    if workers <= 1:
        return map(fn, items)
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(workers, thread_name_prefix="score") as pool:
        return list(pool.map(fn, items))


def resample_uv(a: np.ndarray, size: int) -> np.ndarray:
    """Area-resample a UV map (T, T[, C]) to (size, size[, C]) float32."""
    if a.shape[0] == size:
        return a.astype(np.float32)
    interp = cv2.INTER_AREA if a.shape[0] > size else cv2.INTER_LINEAR
    return cv2.resize(a.astype(np.float32), (size, size), interpolation=interp)


def resample_mask(m: np.ndarray, size: int) -> np.ndarray:
    return resample_uv(m.astype(np.float32), size) > 0.999


def wrinkle_texels(u) -> np.ndarray:
    """(T, T) bool: texels of a UVTruth where the true detailed and wrinkle-free normals (unit)
    differ by more than WRINKLE_THRESHOLD_DEG, inside its mask (a dot product against the
    threshold's cosine: the same test as the angle, at a fraction of its cost)."""
    dot = np.einsum("ijk,ijk->ij", u.normal_detailed, u.normal_smooth, dtype=np.float64)
    return (dot < np.cos(np.radians(WRINKLE_THRESHOLD_DEG))) & u.mask


@dataclass
class UVTruthAt:
    """The truth's UV maps at the reconstruction's UV size."""

    normal: dict[str, np.ndarray]      # expression -> detailed normals (T, T, 3)
    ndm: dict[str, np.ndarray]         # expression -> true NDM (T, T, 3)
    wrinkle: dict[str, np.ndarray]     # expression -> (T, T) bool
    mask: np.ndarray                   # (T, T) bool, skin texels of the layout
    regions: np.ndarray                # (T, T) int, sub-region index


class Scorer:
    """Holds the truth of one dataset; scores any number of reconstructions of it."""

    def __init__(self, capture: Capture, truth: Truth):
        self.capture, self.truth = capture, truth
        self._uv: dict[int, UVTruthAt] = {}
        self._wrinkles: dict[str, np.ndarray] = {}
        self._uv_lock = threading.Lock()
        self.codes = truth.doc.get("region_codes", {"skin": 1})

    @classmethod
    def open(cls, dataset) -> "Scorer":
        """The scorer of a dataset folder: its capture and its truth, each read and checked."""
        from facedetail.formats.capture_format import read_capture
        from synthetic_capture.truth_format import read_truth

        return cls(read_capture(dataset), read_truth(dataset))

    @cached_property
    def generic(self):
        """The capture's generic head (TriMesh with UVs)."""
        from facedetail.formats.mesh_io import read_ply

        return read_ply(self.capture.root / self.capture.generic_head)

    @cached_property
    def generic_uv_markers(self) -> np.ndarray:
        """(M, 2) the markers' UVs on the generic head (the UV layout's landmarks)."""
        return self.generic.uv[self.capture.markers.vertex_indices]

    @cached_property
    def face_vertices(self) -> np.ndarray:
        """Indices of the generic head's face vertices (``face_vertices``)."""
        return face_vertices(self.generic, self.labels_uv, self.codes)

    def below_chin(self, face_idx: np.ndarray) -> np.ndarray | None:
        """(len(face_idx),) bool: which of the generic head's vertices ``face_idx`` lie below
        the chin (``face_parts``); None when the capture has no marker called ``chin``."""
        return face_parts(self.generic, self.capture.markers, face_idx)

    def wrinkles(self, e: str, uv=None) -> np.ndarray:
        """(T, T) bool at the truth's UV size: expression ``e``'s wrinkle texels (cached;
        ``uv``: its UVTruth, if already read)."""
        if e not in self._wrinkles:
            self._wrinkles[e] = wrinkle_texels(uv if uv is not None else self.truth.uv_maps(e))
        return self._wrinkles[e]

    def build_surface(self, e: str) -> SurfaceDistance:
        """Distance queries to ``e``'s true detailed mesh."""
        true = self.truth.mesh(e, "detailed")
        return SurfaceDistance(true.vertices, true.faces)

    @cached_property
    def labels_uv(self) -> np.ndarray:
        """(T, T) uint8 region codes of the truth's UV layout (only these are kept: the albedo
        file's colour layers are ~0.5 GB at the default resolution)."""
        return self.truth.albedo()["labels"]

    def uv_truth(self, size: int, generic_uv_markers: np.ndarray) -> UVTruthAt:
        with self._uv_lock:           # built once, whichever thread asks first
            if size not in self._uv:
                self._uv[size] = self._build_uv_truth(size, generic_uv_markers)
            return self._uv[size]

    def _build_uv_truth(self, size: int, generic_uv_markers: np.ndarray) -> UVTruthAt:
        skin = resample_mask(self.labels_uv == self.codes["skin"], size)
        normal, ndm, wrinkle = {}, {}, {}

        def one(e):                          # each expression's maps, read once
            u = self.truth.uv_maps(e)
            return (unit(resample_uv(u.normal_detailed, size)), resample_uv(u.ndm_true, size),
                    resample_uv(self.wrinkles(e, u).astype(np.float32), size) > 0.25,
                    resample_mask(u.mask, size))

        self.truth.uv_maps(self.truth.neutral)   # its base layers first, in this thread
        for e, (n, d, w, m) in zip(self.truth.expressions,
                                   ordered_map(one, self.truth.expressions)):
            normal[e], ndm[e], wrinkle[e] = n, d, w
            skin &= m
        try:
            labels = region_labels(generic_uv_markers, self.truth.marker_ids, size)
        except InputError:  # not the standard marker layout: no per-region split
            labels = np.full((size, size), -1)
        return UVTruthAt(normal, ndm, wrinkle, skin, labels)

    # ---------------------------------------------------------------------------------------

    def markers(self, recon: Reconstruction) -> dict:
        est, true, found, reproj = [], [], [], []
        for e in recon.expressions:
            pos, f = recon.markers(e)
            est.append(pos)
            found.append(f)
            true.append(self.truth.markers_mm(e))
            reproj += list(recon.doc["expressions"][e]["markers"]["reprojection_px"].values())
        tri = point_errors_mm(np.concatenate(est), np.concatenate(true), np.concatenate(found))
        r = np.asarray(reproj, np.float64)
        rep = {"mean": float(r.mean()), "median": float(np.median(r)), "max": float(r.max())} \
            if len(r) else {"count": 0}
        return {"triangulation_error_mm": tri, "reprojection_px": rep}

    def normals(self, recon: Reconstruction) -> dict:
        """Center-view normals against the truth's, pooled over expressions."""
        return self.normals_methods({"": recon})[""]

    def normals_methods(self, recons: dict, coarse_from: Reconstruction | None = None) -> dict:
        """``normals`` of several reconstructions (method -> Reconstruction) of this capture,
        like for like (validation.scoring.center_view): each expression's truth read once, every
        method scored on the skin pixels all of them cover, its own coverage beside it.
        ``coarse_from``: adds the ``none`` column (that reconstruction's coarse head)."""
        from validation.scoring.center_view import center_view_scores

        return center_view_scores(self, recons, None, coarse_from)["normals"]

    def _wrinkle_pixels(self, e: str, tv) -> np.ndarray:
        """(H, W) bool: the pixels whose surface lies in the expression's wrinkle texels."""
        wr = self.wrinkles(e)
        T = wr.shape[0]
        j = np.clip((tv.uv[..., 0] * T).astype(int), 0, T - 1)
        i = np.clip((tv.uv[..., 1] * T).astype(int), 0, T - 1)
        return wr[i, j] & tv.mask

    def ndm_errors(self, ndm: np.ndarray, valid: np.ndarray, expr: str, ut: UVTruthAt,
                   memo: dict | None = None) -> dict:
        """NDM metrics of one expression's UV NDM (T, T, 3) with its valid mask (T, T).
        ``memo``: a dict kept while several NDMs of ``expr`` are scored on one mask (the true
        NDM's scale bands are then split once)."""
        m = valid & ut.mask
        n0 = ut.normal[self.truth.neutral]
        err = np.zeros(m.shape)
        err[m] = ndm_angular_error_deg(n0[m], ndm[m], ut.normal[expr][m])
        out = {"skin": err[m], "wrinkle": err[m & ut.wrinkle[expr]]}
        for k, r in enumerate(REGIONS):
            if (ut.regions == k).any():
                out[f"region.{r}"] = err[m & (ut.regions == k)]
        sigma = BAND_SIGMA_UV * m.shape[0]
        key = (expr, sigma, hashlib.sha1(np.packbits(m)).hexdigest())
        split = None if memo is None else memo.get(key)
        if split is None:
            split = split_by_scale(ut.ndm[expr], m, sigma)
            if memo is not None:
                memo[key] = split
        bands = ndm_band_errors_deg(n0, np.where(m[..., None], ndm, 0), ut.ndm[expr], m, sigma,
                                    true_split=split)
        wr_in_m = ut.wrinkle[expr][m]
        out["band.coarse"] = bands["coarse"]
        out["band.wrinkle"] = bands["fine"][wr_in_m]
        out["_map"] = err
        out["_mask"] = m
        return out

    def normal_errors(self, normals: np.ndarray, valid: np.ndarray, expr: str,
                      ut: UVTruthAt) -> dict:
        """Detailed-normal metrics of one expression: the angle (deg) between normals (T, T, 3)
        in UV (a head's normals with a detail map, facedetail.synthesis.composition) and the
        truth's detailed normals, on the skin texels of ``valid`` (T, T), and on its wrinkles;
        the layout of ndm_errors (for NDMPool)."""
        m = valid & ut.mask
        err = np.zeros(m.shape)
        err[m] = angular_error_deg(normals[m], ut.normal[expr][m])
        return {"skin": err[m], "wrinkle": err[m & ut.wrinkle[expr]], "_map": err, "_mask": m}

    def ndm_uv(self, recon: Reconstruction, generic_uv_markers: np.ndarray,
               zero: bool = False, keep_maps: int | None = None) -> tuple[dict, dict]:
        """UV-space NDM metrics of one reconstruction (``zero``: of an all-zero NDM on its
        texels, the no-detail reference). Returns (metrics, maps); see ndm_uv_methods."""
        key = NONE if zero else "recon"
        metrics, maps = self.ndm_uv_methods({"recon": recon}, generic_uv_markers, keep_maps)
        return metrics[key], maps[key]

    def ndm_uv_methods(self, recons: dict, generic_uv_markers: np.ndarray,
                       keep_maps: int | None = None,
                       maps_of: list[str] | None = None) -> tuple[dict, dict]:
        """UV-space NDM metrics of several reconstructions (method -> Reconstruction) of this
        capture and of ``none`` (an all-zero NDM), pooled over the expressions but the
        neutral, like for like: each expression's texels are those of the layout's skin that
        every reconstruction has an NDM for (validation.scoring.comparison); ``coverage`` is each
        method's own share of the skin texels any of them covers, and ``none``'s
        ``compared_share`` the share that all of them cover (the texels scored). Returns ({column: metrics}, {column: {expression: (error map,
        mask)}}) with the maps of the first ``keep_maps`` expressions (default all), or of the
        expressions ``maps_of``."""
        sizes = {r.doc["parameters"]["uv_size"] for r in recons.values()}
        if len(sizes) != 1:
            raise InputError(None, "uv_size", f"methods compared texel by texel need one UV size, "
                                              f"got {sorted(sizes)}")
        ut = self.uv_truth(int(sizes.pop()), generic_uv_markers)
        first = next(iter(recons.values()))
        names = [e for e in first.expressions if e != first.doc["neutral"]
                 and all(e in r.expressions for r in recons.values())]

        def one(e):
            uv = {m: r.layers(e, "uv") for m, r in recons.items()}
            common = common_valid([u["ndm_valid"] for u in uv.values()], ut.mask)
            seen = ut.mask & np.logical_or.reduce([u["ndm_valid"] for u in uv.values()])
            memo: dict = {}
            out = {m: (self.ndm_errors(u["ndm"], common, e, ut, memo),
                       coverage(u["ndm_valid"], seen)) for m, u in uv.items()}
            zero = np.zeros_like(next(iter(uv.values()))["ndm"])
            out[NONE] = (self.ndm_errors(zero, common, e, ut, memo), coverage(common, seen))
            return out

        pools = {m: NDMPool(keep_maps, maps_of) for m in [*recons, NONE]}
        cover: dict = {m: [] for m in pools}
        for e, rows in zip(names, ordered_map(one, names)):   # in order: deterministic pools
            for m, (errs, cov) in rows.items():
                pools[m].add(e, errs)
                cover[m].append(cov)
        metrics = {}
        for m, pool in pools.items():
            metrics[m] = pool.metrics()
            if m != NONE:
                metrics[m]["coverage"] = share(cover[m])
        metrics[NONE]["compared_share"] = share(cover[NONE])
        return metrics, {m: p.maps for m, p in pools.items()}

    def geometry(self, recon: Reconstruction, face_vertices: np.ndarray,
                 known: dict | None = None) -> dict:
        """Distance (mm) of the deformed generic head's face vertices from the true detailed
        mesh, averaged over the expressions. ``known``: expression -> coarse_distance already
        computed (e.g. by score_synthesis_methods, which has the true surface at hand)."""
        known = known or {}
        todo = [e for e in recon.expressions if e not in known]
        got = dict(zip(todo, ordered_map(
            lambda e: self.coarse_distance(recon, e, face_vertices), todo)))
        d = [known[e] if e in known else got[e] for e in recon.expressions]
        return {"coarse_to_true_mm": _mean_stats(d)}

    def coarse_distance(self, recon: Reconstruction, e: str, face_vertices: np.ndarray,
                        surface: SurfaceDistance | None = None) -> dict:
        """One expression's distance stats (mm) of the coarse head's face vertices from the
        true detailed mesh (``surface``: its SurfaceDistance, if already built), and the same
        above and below the chin (``below_chin``) where the capture marks it."""
        d = (surface or self.build_surface(e)).to(recon.coarse_mesh(e).vertices[face_vertices])
        out = summary_stats(d, DISTANCE_KEYS)
        below = self.below_chin(face_vertices)
        if below is not None:
            out.update(above_chin=summary_stats(d[~below], DISTANCE_KEYS),
                       below_chin=summary_stats(d[below], DISTANCE_KEYS))
        return out


class NDMPool:
    """Collects per-expression NDM errors (from Scorer.ndm_errors) into pooled statistics, a
    per-expression wrinkle median and the error maps for the report."""

    def __init__(self, keep_maps: int | None = None, maps_of: list[str] | None = None):
        self.pooled: dict[str, list] = {}
        self.per_expr: dict = {}
        self.maps: dict = {}       # expression -> (error map (T, T) float32, mask (T, T))
        self.keep_maps = keep_maps  # how many expressions' maps to keep (None: all)
        self.maps_of = maps_of      # or: exactly these expressions' maps

    def _keeps(self, expr: str) -> bool:
        if self.maps_of is not None:
            return expr in self.maps_of
        return self.keep_maps is None or len(self.maps) < self.keep_maps

    def add(self, expr: str, errs: dict) -> None:
        errs = dict(errs)
        err_map, mask = errs.pop("_map"), errs.pop("_mask")
        if self._keeps(expr):
            self.maps[expr] = (err_map.astype(np.float32), mask)
        for k, v in errs.items():
            self.pooled.setdefault(k, []).append(v)
        w, k = errs["wrinkle"], errs["skin"]
        entry = {"skin": {"angular_error_deg": {"median": float(np.median(k))}}} if len(k) else {}
        if len(w):  # an expression without wrinkles has no wrinkle score (not a zero)
            entry["wrinkle"] = {"angular_error_deg": {"median": float(np.median(w))}}
        self.per_expr[expr] = entry

    def metrics(self) -> dict:
        out = nest({k: {"angular_error_deg": angular_stats(np.concatenate(v))}
                    for k, v in self.pooled.items()})
        out["expression"] = self.per_expr
        return out


def nest(flat: dict) -> dict:
    """{"a.b": v} -> {"a": {"b": v}} (one level per dot)."""
    out: dict = {}
    for k, v in flat.items():
        node = out
        parts = k.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = v
    return out


DISTANCE_KEYS = ("mean", "rms", "p90", "max")
#: how far below the chin marker the chin still counts as face: the marker sits on the chin's
#: front, and its underside reaches a few millimetres lower (the generic head, mm)
CHIN_MARGIN_MM = 5.0


def face_parts(generic, markers, face_idx: np.ndarray) -> np.ndarray | None:
    """(len(face_idx),) bool, True below the chin: the generic head's vertices ``face_idx``
    lower (world +Y up) than its ``chin`` marker less CHIN_MARGIN_MM — under the jaw and down
    the neck, which a projector above the cameras leaves in the chin's shadow and the center
    camera sees at a grazing angle. None when ``markers`` has no ``chin``."""
    if "chin" not in markers.ids:
        return None
    chin_y = generic.vertices[markers.vertex_indices[markers.ids.index("chin")], 1]
    return generic.vertices[np.asarray(face_idx), 1] < chin_y - CHIN_MARGIN_MM


def _mean_stats(per_expression: list[dict]) -> dict:
    """Each distance statistic averaged over the expressions, the parts' likewise (a part
    empty in some expression: averaged over the others)."""
    out = {k: float(np.mean([x[k] for x in per_expression])) for k in DISTANCE_KEYS}
    for part in ("above_chin", "below_chin"):
        got = [x[part] for x in per_expression if x.get(part, {}).get("count")]
        if got:
            out[part] = {k: float(np.mean([x[k] for x in got])) for k in DISTANCE_KEYS}
    return out


def face_vertices(generic, labels_uv: np.ndarray, codes: dict) -> np.ndarray:
    """Indices of the generic head's vertices on the face: labelled skin, brow, lip, marker or
    blemish in the template's UV labels (not eyes, not background) and facing forward."""
    from facedetail.formats.mesh_io import vertex_normals

    T = labels_uv.shape[0]
    j = np.clip((generic.uv[:, 0] * T).astype(int), 0, T - 1)
    i = np.clip((generic.uv[:, 1] * T).astype(int), 0, T - 1)
    keep = [codes[k] for k in ("skin", "brow", "lip", "marker", "blemish") if k in codes]
    front = vertex_normals(generic.vertices, generic.faces)[:, 2] > 0.2
    return np.flatnonzero(np.isin(labels_uv[i, j], keep) & front)


@dataclass
class SynthesisScore:
    metrics: dict
    maps: dict = field(default_factory=dict)


def score_synthesis(scorer: Scorer, recon: Reconstruction, protos, targets: dict,
                    face_idx: np.ndarray) -> SynthesisScore:
    """Synthesise each target expression from ``protos`` less itself and score it.

    targets : expression -> (M, 3) target marker positions (the expression's triangulated
    markers: what a motion-capture system would give). Scores the NDM (as ndm_uv), the
    synthesised markers G_new and deformed head against the truth, and the texture against the
    expression's own captured texture.
    """
    return score_synthesis_methods(scorer, {"": (recon, protos, targets)}, face_idx)[""]


def score_synthesis_methods(scorer: Scorer, jobs: dict, face_idx: np.ndarray,
                            keep_maps: int | None = None, coarse_of: Reconstruction | None = None,
                            coarse_out: dict | None = None, detailed_only: bool = False) -> dict:
    """score_synthesis for several methods at once: jobs : method -> (recon, protos, targets).
    Expressions are the outer loop, so each true mesh is read and indexed once for every
    method. Returns method -> SynthesisScore (with the error maps of the first ``keep_maps``
    targets; default all). ``coarse_of``: a reconstruction whose coarse head is also measured
    against each target's true mesh while it is at hand (Scorer.coarse_distance), into
    ``coarse_out`` (expression -> stats). ``detailed_only``: score the detailed normals (and
    the coverage) alone, for maps that are not NDMs (a composition's): no NDM, marker,
    geometry or texture scores, and no true mesh read."""
    from facedetail.synthesis.composition import HeadNormalsUV, detailed_normals_uv
    from facedetail.synthesis.synthesizer import Synthesizer
    from validation.scoring.metrics_images import psnr

    rasters: dict = {}            # UV size -> HeadNormalsUV, shared by the worker threads
    lock = threading.Lock()

    def raster(generic, T):
        with lock:
            if T not in rasters:
                rasters[T] = HeadNormalsUV(generic, T)
            return rasters[T]

    def one(e: str) -> dict:
        """Every method's scores of target ``e`` (runs in a worker thread), like for like: the
        NDMs on the skin texels every method's synthesis covers (and ``none``, zeros, on the
        same), the textures on those where every method also has its own captured texture."""
        made = {}
        for m, (recon, protos, targets) in jobs.items():
            if e in targets:
                subset = protos.without([e]) if e in protos.names else protos
                made[m] = (recon, protos, Synthesizer(subset).synthesize(targets[e]))
        if not made:
            return {}
        _, protos0, res0 = next(iter(made.values()))
        ut = scorer.uv_truth(res0.ndm_uv.shape[0], protos0.generic.uv[protos0.marker_vertices])
        common = common_valid([res.valid_uv for _, _, res in made.values()], ut.mask)
        seen = ut.mask & np.logical_or.reduce([res.valid_uv for _, _, res in made.values()])
        if not detailed_only:
            own = {m: recon.layers(e, "uv") for m, (recon, _, _) in made.items()}
            tex_ok = common_valid([o["valid"] for o in own.values()], common)
        surface = None if detailed_only else scorer.build_surface(e)
        distance: dict = {}     # methods on one coarse stage synthesise the same head: once
        memo: dict = {}
        out = {}
        ras = raster(protos0.generic, res0.ndm_uv.shape[0])

        def detailed(res, zero=False):
            n, nmask = detailed_normals_uv(res.vertices, protos0.generic,
                                           0 * res.ndm_uv if zero else res.ndm_uv, res.valid_uv,
                                           ras)
            return scorer.normal_errors(n, common & nmask, e, ut)
        for m, (recon, protos, res) in made.items():
            if res.degradations:         # a blend-weight solve that did not converge
                degraded[m] = degraded.get(m, 0) + len(res.degradations)
            if detailed_only:
                out[m] = (None, None, None, None, coverage(res.valid_uv, seen), detailed(res))
                continue
            key = res.vertices.tobytes()
            if key not in distance:
                distance[key] = mesh_distance_mm(res.vertices[face_idx], surface)["mean"]
            out[m] = (scorer.ndm_errors(res.ndm_uv, common, e, ut, memo),
                      res.markers - scorer.truth.markers_mm(e),
                      distance[key],
                      psnr(res.texture_uv, own[m]["texture"], tex_ok, data_range=1.0)
                      if tex_ok.any() else None,
                      coverage(res.valid_uv, seen), detailed(res))
        zero = np.zeros_like(res0.ndm_uv)
        out[NONE] = (None if detailed_only else scorer.ndm_errors(zero, common, e, ut, memo),
                     None, None, None, coverage(common, seen), detailed(res0, zero=True))
        if coarse_of is not None and not detailed_only:
            coarse[e] = scorer.coarse_distance(coarse_of, e, face_idx, surface)
        return out

    coarse = coarse_out if coarse_out is not None else {}
    degraded: dict = {}             # method -> degradations recorded by its syntheses
    # per method: pool, marker errors, geometry, texture psnr, coverage, detailed normals' pool
    acc = {m: (NDMPool(keep_maps), [], [], [], [], NDMPool(0)) for m in [*jobs, NONE]}
    names = list(dict.fromkeys(e for _, _, targets in jobs.values() for e in targets))
    for e, scores in zip(names, ordered_map(one, names)):   # in order: deterministic pools
        for m, (ndm, marker, geometry, tex, cov, normals) in scores.items():
            pool, marker_err, geo, tex_psnr, cover, detail_pool = acc[m]
            if ndm is not None:
                pool.add(e, ndm)
            detail_pool.add(e, normals)
            cover.append(cov)
            if marker is not None:
                marker_err.append(marker)
                geo.append(geometry)
            if tex is not None:
                tex_psnr.append(tex)
    out = {}
    for m, (pool, marker_err, geo, tex_psnr, cover, detail_pool) in acc.items():
        if not detail_pool.per_expr:
            continue
        metrics = pool.metrics() if pool.per_expr else {}
        metrics["detailed"] = {k: v for k, v in detail_pool.metrics().items()
                               if k != "expression"}
        metrics["coverage" if m != NONE else "compared_share"] = share(cover)
        if marker_err:
            d = np.linalg.norm(np.concatenate(marker_err), axis=1)
            metrics["markers_mm"] = {"rms": float(np.sqrt(np.mean(d ** 2))),
                                     "max": float(d.max())}
            metrics["geometry_mm"] = {"mean": float(np.mean(geo))}
        finite = [p for p in tex_psnr if np.isfinite(p)]
        if finite:
            metrics["texture_psnr_db"] = {"mean": float(np.mean(finite))}
        if m != NONE:
            metrics["degradations"] = degraded.get(m, 0)
        out[m] = SynthesisScore(metrics, pool.maps)
    return out
