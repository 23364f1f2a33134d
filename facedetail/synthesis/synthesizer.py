"""Thesis Chapter 4: a novel detailed expression from a configuration of feature points.

From the prototypes of a reconstruction (each with its triangulated markers G_i^S, its UV-space
NDM and texture), a target configuration G^N gives, per sub-region of 4.2, the blend weights of
4.1 (an active-set QP); the region's NDM and texture are the weighted sums of the prototypes'
(aligned texel by texel through the shared UV layout), blended gradually across region
boundaries; the geometry is G_new = Σ wᵢ G_iˢ and the generic head is deformed to it by the RBF
of 4.3.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from facedetail.errors import InputError
from facedetail.formats.mesh_io import TriMesh
from facedetail.formats.recon_format import Reconstruction
from facedetail.synthesis.blend_weights import (
    DEFAULT_SOLVER,
    SOLVERS,
    BlendNotConverged,
    blend_weights,
)
from facedetail.synthesis.composition import THESIS, HeadNormalsUV, check_composition, detail_maps
from facedetail.synthesis.editing import PrototypeRange
from facedetail.synthesis.rbf import MeshDeformer
from facedetail.synthesis.regions import REGION_MARKERS, REGIONS, RegionBlender, region_weight_maps


@dataclass
class PrototypeSet:
    """The prototypes' data, stacked. names (m,), markers (m, M, 3) mm, ndm (m, T, T, 3): the
    detail map each adds to a head under ``composition`` (facedetail.synthesis.composition: the
    NDM itself for ``thesis``), texture
    (m, T, T, 3), valid (m, T, T) bool; the generic head and its marker vertices."""

    names: list[str]
    marker_ids: list[str]
    markers: np.ndarray
    ndm: np.ndarray
    texture: np.ndarray
    valid: np.ndarray
    generic: TriMesh
    marker_vertices: np.ndarray
    neutral_markers: np.ndarray
    composition: str = THESIS

    @classmethod
    def from_reconstruction(cls, recon: Reconstruction, generic: TriMesh,
                            marker_vertices: np.ndarray, exclude=(),
                            composition: str = THESIS) -> "PrototypeSet":
        """Every reconstructed expression that is not held out (nor in ``exclude``), with the
        detail maps of ``composition`` (composition.detail_maps)."""
        check_composition(composition)
        held = set(recon.doc.get("held_out", [])) | set(exclude)
        names = [e for e in recon.expressions if e not in held]
        if len(names) < 2:
            raise InputError(str(recon.root), "expressions",
                             f"expected at least 2 prototypes, got {len(names)}")
        markers, ndm, tex, valid = [], [], [], []
        head_uv = neutral = None        # the other compositions' rasteriser and neutral head
        for e in names:
            pos, found = recon.markers(e)
            coarse = recon.coarse_mesh(e).vertices
            # a marker missed in one prototype: its coarse head (RBF through the others) says where
            markers.append(np.where(found[:, None], pos, coarse[marker_vertices]))
            uv = recon.layers(e, "uv")
            if head_uv is None and composition != THESIS:
                head_uv = HeadNormalsUV(generic, uv["ndm"].shape[0])
                neutral = recon.coarse_mesh(recon.doc["neutral"]).vertices
            ndm.append(detail_maps(composition, uv, coarse, neutral, head_uv))
            tex.append(uv["texture"])
            valid.append(uv["ndm_valid"])
        neutral = names.index(recon.doc["neutral"]) if recon.doc["neutral"] in names else None
        neu = markers[neutral] if neutral is not None else np.mean(markers, axis=0)
        return cls(names, recon.marker_ids, np.stack(markers), np.stack(ndm).astype(np.float32),
                   np.stack(tex).astype(np.float32), np.stack(valid), generic,
                   np.asarray(marker_vertices), neu, composition)


    def without(self, names) -> "PrototypeSet":
        """The same set less some prototypes (leave-one-out), sharing the arrays' memory."""
        keep = [i for i, n in enumerate(self.names) if n not in set(names)]
        if len(keep) < 2:
            raise InputError(None, "prototypes", "expected at least 2 prototypes to remain")
        return PrototypeSet([self.names[i] for i in keep], self.marker_ids, self.markers[keep],
                            self.ndm[keep], self.texture[keep], self.valid[keep], self.generic,
                            self.marker_vertices, self.neutral_markers, self.composition)


@dataclass
class Synthesis:
    """A synthesised expression. weights (R, m) per region; markers (M, 3) G_new; ndm_uv,
    texture_uv (T, T, 3); valid_uv (T, T); vertices (V, 3) of the deformed generic head;
    clamping: the editing report (empty when nothing was clamped); degradations: one dict per
    QP that did not reach its KKT certificate (4.1 per region, ``stage="blend_weights"``; the
    4.3.1 projection of a marker, ``stage="clamp"``), whose weights are feasible but not
    certified optimal; empty when every solve converged."""

    weights: np.ndarray
    markers: np.ndarray
    ndm_uv: np.ndarray
    texture_uv: np.ndarray
    valid_uv: np.ndarray
    vertices: np.ndarray
    clamping: list = field(default_factory=list)
    degradations: list = field(default_factory=list)

    @property
    def converged(self) -> bool:
        """Every QP of this synthesis reached its certificate."""
        return not self.degradations


def clamp_degradations(report: list) -> list:
    """The 4.3.1 clamping report's entries whose hull projection did not converge, as
    degradation records (stage "clamp")."""
    return [{"stage": "clamp", "marker": c["marker"], "solver": c["solver"],
             "iterations": c["iterations"], "message": c["message"]}
            for c in report if not c.get("converged", True)]


class Synthesizer:
    """Precomputes what every edit shares (region maps restricted to the face, their supports,
    the RBF's vertex matrix), so that an edit costs 8 small QPs (warm-started from the previous
    edit), a sparse weighted sum over each region's support, and one matrix product.

    solver: the 4.1 QP solver (:data:`facedetail.synthesis.blend_weights.SOLVERS`; default
    DAQP, see that module). strict: a QP that does not converge raises
    :class:`~facedetail.synthesis.blend_weights.BlendNotConverged`; otherwise it is recorded in
    :attr:`Synthesis.degradations` and its feasible weights are used. map_threads: 2 blends
    the texture in a second thread (interactive editing: ``facedetail edit``), 1 none."""

    def __init__(self, protos: PrototypeSet, *, ramp_width: float = 0.03, solver: str | None = None,
                 strict: bool = False, map_threads: int = 1):
        self.solver = DEFAULT_SOLVER if solver is None else solver
        if self.solver not in SOLVERS:
            raise InputError(None, "synthesis.solver", f"expected one of {', '.join(SOLVERS)}, "
                                                       f"got {self.solver!r}")
        self.strict = bool(strict)
        self.p = protos
        self.m = protos.ndm.shape[0]
        T = protos.ndm.shape[1]
        ids = protos.marker_ids
        marker_uv = protos.generic.uv[protos.marker_vertices]
        self.face = protos.valid.any(axis=0)  # texels any prototype has details for
        known = all(i in ids for r in REGIONS for i in REGION_MARKERS[r])
        if known:  # the 8 sub-regions of 4.2, each driven by its own feature points
            self.regions = list(REGIONS)
            self.region_maps = region_weight_maps(marker_uv, ids, T, ramp_width=ramp_width,
                                                  mask=self.face)
            self.region_idx = [np.array([ids.index(i) for i in REGION_MARKERS[r]])
                               for r in self.regions]
        else:  # a marker layout other than the standard one: the whole face is one region
            self.regions = ["face"]
            self.region_maps = self.face[None].astype(np.float32)
            self.region_idx = [np.arange(len(ids))]
        self.blender = RegionBlender(self.region_maps)
        self.range = PrototypeRange(protos.markers, marker_ids=ids, solver=self.solver,
                                    strict=self.strict)
        self.coverage = protos.valid.astype(np.float32)[..., None]  # (m, T, T, 1)
        generic = protos.generic
        self.deformer = MeshDeformer(generic.vertices, generic.vertices[protos.marker_vertices])
        self._last = None  # the previous edit's weights: a warm start for the next
        # map_threads 2: the texture is blended in a second thread while this one blends the
        # coverage and NDM (OpenCV's arithmetic releases the GIL); same bits, for interactive
        # editing. 1 (batch synthesis, whose callers already run one process per core): none.
        self.map_threads = int(map_threads)
        self._pool = None                  # (pid, executor): made in the process that uses it

    def _blend_pool(self):
        """The second blending thread, or None (map_threads 1). Made per process: a thread does
        not survive a fork, and `facedetail edit` forks its server after the first synthesis."""
        if self.map_threads <= 1:
            return None
        if self._pool is None or self._pool[0] != os.getpid():
            self._pool = (os.getpid(), ThreadPoolExecutor(1, thread_name_prefix="blend"))
        return self._pool[1]

    def weights(self, target: np.ndarray, w_prev: np.ndarray | None = None,
                temporal: float = 0.0, *, degradations: list | None = None) -> np.ndarray:
        """Per-region blend weights (R, m) for target markers (M, 3): the QP of 4.1 per region.

        A region whose QP did not converge is appended to ``degradations`` (a dict: stage,
        region, solver, iterations, objective_mm2, message); with ``strict``, or with no list
        to record it in, it raises :class:`BlendNotConverged` instead."""
        W = np.zeros((len(self.regions), self.m))
        for r, idx in enumerate(self.region_idx):
            G = self.p.markers[:, idx, :].reshape(self.m, -1).T  # (3·|idx|, m)
            g = target[idx].ravel()
            kw = {} if w_prev is None else {"w_prev": w_prev[r], "temporal": temporal}
            w0 = None if self._last is None else self._last[r]
            res = blend_weights(G, g, w0=w0, solver=self.solver, **kw)  # 4.1
            if not res.converged:
                record = {"stage": "blend_weights", "region": self.regions[r], "solver": res.solver,
                          "iterations": res.iterations, "objective_mm2": res.objective,
                          "message": "the 4.1 QP did not converge; its weights are feasible "
                                     "but not certified optimal"}
                if self.strict or degradations is None:
                    raise BlendNotConverged(f"region {self.regions[r]}: {record['message']} "
                                            f"({res.solver}, {res.iterations} iterations)")
                degradations.append(record)
            W[r] = res.w
        self._last = W
        return W

    def geometry(self, W: np.ndarray) -> np.ndarray:
        """G_new = Σ wᵢ G_iˢ (4.3), each marker with the mean weights of its regions. (M, 3)."""
        M = self.p.markers.shape[1]
        acc, cnt = np.zeros((M, 3)), np.zeros(M)
        for r, idx in enumerate(self.region_idx):
            acc[idx] += np.tensordot(W[r], self.p.markers[:, idx, :], axes=1)
            cnt[idx] += 1
        return acc / np.maximum(cnt, 1)[:, None]

    def synthesize(self, target: np.ndarray, *, clamp: bool = True, w_prev=None,
                   temporal: float = 0.0) -> Synthesis:
        """A novel expression from target marker positions (M, 3) mm."""
        target = np.asarray(target, np.float64)
        if target.shape != self.p.markers.shape[1:]:
            raise InputError(None, "markers", f"expected {self.p.markers.shape[1]} x 3 positions, "
                                              f"got {target.shape}")
        report, degradations = [], []
        if clamp:  # 4.3.1: control points move only within the prototypes' range
            target, report = self.range.clamp(target)
            degradations += clamp_degradations(report)
        W = self.weights(target, w_prev, temporal, degradations=degradations)
        # 4.2, with the boundary ramps. A prototype without details at a texel (a marker, a
        # skipped region) gives no vote there: the NDM is renormalised by the weight that did.
        pool = self._blend_pool()
        tex = None if pool is None else pool.submit(self.blender.blend, self.p.texture, W)
        cover = self.blender.blend(self.coverage, W)[..., 0]
        valid = cover > 0.5
        valid &= self.face
        inv = np.reciprocal(np.maximum(cover, 0.5, out=cover), out=cover)  # in place: cheap
        inv *= valid
        ndm = self.blender.blend(self.p.ndm, W)
        ndm *= inv[..., None]
        g_new = self.geometry(W)
        verts = self.deformer(g_new)                  # 4.3: RBF deformation of the generic head
        tex = self.blender.blend(self.p.texture, W) if tex is None else tex.result()
        return Synthesis(W, g_new, ndm, tex, valid, verts, report, degradations)
