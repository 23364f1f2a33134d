"""ImportedHead: a head package's subject with the procedural head's interface and truth.

The capture uses it exactly as synthetic_capture.head.Head (faces, uv, neutral_vertices,
face_vertex_mask, texture_size, albedo_layers, albedo(), labels, uv_mask, marker_ids,
marker_vertices, marker_colour_linear, marker_diameter_mm, geometry(controls), geometries(),
wrinkle_lines, wrinkle_height_at(), wrinkle_regions_uv(), generic_head()); ``controls`` of an
imported head are an expression's weights over the package's shapes (blendshapes and full-mesh
expressions, see spec.py).

An expression: coarse = neutral + sum_i w_i (B_i - neutral) (a full mesh alone: itself,
exactly); the face region subdivided to the resolution's edge rule (subdivide.py: "default"
0.5 mm over the face, as the procedural head; "tiny" the procedural tiny head's 3.5 mm); then
displaced along its smooth normals by the wrinkle height (detail.py). Normals are area-weighted
and welded across UV seams, as the procedural head's. UV maps are (T, T) in the package's own
UVs; T is the package's texture size ("tiny": at most TINY_TEXTURE), texels outside its UV
islands are outside uv_mask.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from facedetail.errors import InputError
from facedetail.formats.mesh_io import TriMesh

from ..head import anatomy
from ..head.albedo import LAYERS
from ..head.identity import sample_identity
from ..head.layout import RESOLUTIONS, edge_target, face_mask
from ..head.markers import (
    MARKER_COLOUR_LINEAR,
    MARKER_DIAMETER_MM,
    MARKER_IDS,
    landmarks,
)
from ..head.mesh import UVMesh, sample_vertices
from . import painting
from .detail import HarnessWrinkles, MapWrinkles, drive_controls
from .subdivide import subdivide
from .texels import fill_uncovered, locate_uv, texel_lookup

TINY_TEXTURE = 256
EDGE_RULES = {"default": replace(RESOLUTIONS["default"], edge_face=0.5),
              "tiny": RESOLUTIONS["tiny"]}


def _resize(img: np.ndarray, T: int) -> np.ndarray:
    import cv2
    if img.shape[0] == T:
        return img
    return cv2.resize(img, (T, T), interpolation=cv2.INTER_AREA if img.shape[0] > T
                      else cv2.INTER_LINEAR).astype(np.float32)


@dataclass
class ImportedGeometry:
    """One expression of an imported head: smooth, detailed (V, 3) mm; their unit vertex
    normals; height (V,) mm; controls (the weights), wrinkle_controls (the harness controls
    they drive); UV maps (computed on first use) (T, T[, 3]) float32, row 0 at v = 0."""

    head: ImportedHead = field(repr=False)
    controls: dict
    wrinkle_controls: dict
    smooth: np.ndarray
    detailed: np.ndarray
    normals_smooth: np.ndarray
    normals_detailed: np.ndarray
    height: np.ndarray

    @cached_property
    def height_uv(self) -> np.ndarray:
        h = self.head._detail.texels(self.controls, self.wrinkle_controls)
        return np.where(self.head.uv_mask, h, 0.0).astype(np.float32)

    @cached_property
    def normals_detailed_uv(self) -> np.ndarray:
        return self.head._uv_normals(self.normals_detailed)

    @cached_property
    def normals_smooth_uv(self) -> np.ndarray:
        return self.head._uv_normals(self.normals_smooth)

    @property
    def uv_mask(self) -> np.ndarray:
        return self.head.uv_mask

    @property
    def marker_positions(self) -> np.ndarray:
        return self.detailed[self.head.marker_vertices]

    def mesh(self, detailed: bool = True) -> TriMesh:
        return TriMesh(self.detailed if detailed else self.smooth, self.head.faces, self.head.uv)


class ImportedHead:
    """See the module docstring. package: a HeadPackage; seed: the harness identity painted
    (albedo, wrinkle lines) unless the package fixes identity_seed; resolution: "default" or
    "tiny"."""

    def __init__(self, package, seed: int, resolution: str):
        lo = package.loaded
        spec = lo.spec
        self.package, self.resolution = package, resolution
        self.seed = int(seed)
        self.paint_seed = self.seed if spec.identity_seed is None else spec.identity_seed
        self.identity = sample_identity(self.paint_seed)
        self._shapes = lo.shapes
        self._drives = package.drives
        rule = EDGE_RULES[resolution]

        def targets(uv, P, start):
            mx, my = package.material(uv[start:], P[start:])
            return edge_target(rule, mx, my)
        poses = [lo.neutral] + [self._coarse(w) for w in package.all_weights().values()]
        self._sub = subdivide(lo.mesh, poses, targets)
        s = self._sub
        self._mesh = UVMesh(s.uv, s.faces, s.weld)
        self.faces, self.uv = s.faces, s.uv
        self.neutral_vertices = s.apply(lo.neutral)
        self._mx, self._my = package.material(self.uv, self.neutral_vertices)
        self._qx, self._qy = anatomy.rest_map(self._mx, self._my)
        self.face_vertex_mask = face_mask(self._mx, self._my) & \
            (anatomy.MOUTH.inside_depth(self._mx, self._my) <= 0.0)
        T = lo.texture_size if resolution == "default" else min(lo.texture_size, TINY_TEXTURE)
        self.texture_size = T
        self._tv, self._bary, covered = texel_lookup(self.uv, self.faces, T)
        self.uv_mask = covered.reshape(T, T)
        self._canvas = package.canvas(T, self.uv, self.faces, self.neutral_vertices,
                                      (self._tv, self._bary, covered))
        self.marker_ids = MARKER_IDS
        self.marker_vertices = package.marker_vertices()
        self.marker_colour_linear = MARKER_COLOUR_LINEAR.copy()
        self.marker_diameter_mm = MARKER_DIAMETER_MM
        if lo.displacement:
            maps = {k: _resize(m, T) for k, m in lo.displacement.items()}
            self._detail = MapWrinkles(maps, package.all_weights(), self.uv, T)
        else:
            self._detail = HarnessWrinkles(self.identity, (self._qx, self._qy), self._canvas)
        self.wrinkle_lines = self._detail.lines

    # --- albedo ----------------------------------------------------------------------------
    @cached_property
    def _neutral_face_normals(self) -> np.ndarray:
        return self._mesh.face_normals(self.neutral_vertices)

    @cached_property
    def _neutral_normals(self) -> np.ndarray:
        return self._mesh.vertex_normals(fn=self._neutral_face_normals)

    def _texel_values(self, values: np.ndarray) -> np.ndarray:
        """(T*T, C) float64 barycentric interpolation of per-vertex values (V, C)."""
        v = np.asarray(values, np.float64)
        b = self._bary.astype(np.float64)
        return sum(v[self._tv[:, k]] * b[:, k:k + 1] for k in range(3))

    def _marker_discs(self):
        T = self.texture_size
        covered = self.uv_mask.ravel()
        P = self._texel_values(self.neutral_vertices)
        N = self._texel_values(self._neutral_normals)
        f, uv, Pn = self.faces, self.uv, self.neutral_vertices
        pix = []
        for vi in self.marker_vertices:   # texel size: mean of mm per unit u and v, / T
            g = f[np.any(f == vi, axis=1)]
            E = np.stack([Pn[g[:, 1]] - Pn[g[:, 0]], Pn[g[:, 2]] - Pn[g[:, 0]]], 2)  # (k, 3, 2)
            D = np.stack([uv[g[:, 1]] - uv[g[:, 0]], uv[g[:, 2]] - uv[g[:, 0]]], 2)  # (k, 2, 2)
            J = E @ np.linalg.inv(D)                     # dP/d(u, v) on each face
            s = np.linalg.norm(J, axis=1).mean(0)        # (su, sv)
            pix.append(0.5 * (s[0] + s[1]) / T)
        return painting.marker_discs(P, N, covered, Pn[self.marker_vertices],
                                     self._neutral_normals[self.marker_vertices],
                                     np.asarray(pix), 0.5 * self.marker_diameter_mm)

    @cached_property
    def _painted(self):
        T = self.texture_size
        discs = self._marker_discs()
        canvas = self._canvas
        coarse = self.package.coarse_canvas(T, self.uv, self.faces, self.neutral_vertices) \
            if T >= 512 else None
        layers, masks = painting.painted(self.identity, canvas, discs, coarse)
        albedo = self.package.loaded.albedo
        if albedo is None:
            return layers, masks
        tex_layers, mk = painting.textured(_resize(albedo, T), discs, MARKER_COLOUR_LINEAR)
        masks = {k: v for k, v in masks.items() if k in painting.TEMPLATE_REGIONS}
        masks["marker"] = mk
        return tex_layers, masks

    @property
    def albedo_layers(self) -> dict:
        """Layer name -> (T, T, 3) float32 linear-RGB contribution (head.albedo.LAYERS)."""
        return self._painted[0]

    @cached_property
    def labels(self) -> np.ndarray:
        """(T, T) uint8 region codes; background outside the UV islands."""
        return painting.labels_of(self._painted[1], self.texture_size, self.uv_mask.ravel())

    def albedo(self, disable: tuple = ()) -> np.ndarray:
        unknown = [d for d in disable if d not in LAYERS]
        if unknown:
            raise InputError(None, "disable", f"unknown albedo layer(s) {unknown}; expected some "
                                              f"of {', '.join(LAYERS)}")
        T = self.texture_size
        out = np.zeros((T, T, 3), np.float32)
        for name in LAYERS:
            if name not in disable:
                out += self.albedo_layers[name]
        return np.clip(out, 0.0, 1.0)

    # --- geometry --------------------------------------------------------------------------
    def _check(self, controls) -> dict:
        if not isinstance(controls, dict):
            raise InputError(None, "controls", "expected a dict of blendshape -> weight")
        out = {}
        for k, v in controls.items():
            if k not in self._shapes:
                raise InputError(None, f"controls.{k}", f"unknown blendshape; the package has "
                                                        f"{', '.join(self._shapes)}")
            out[k] = float(v)
        return out

    def _coarse(self, weights: dict) -> np.ndarray:
        lo = self.package.loaded
        items = [(k, w) for k, w in weights.items() if w != 0.0]
        if not items:
            return lo.neutral.copy()
        if len(items) == 1 and items[0][1] == 1.0:
            return lo.shapes[items[0][0]].copy()
        P = lo.neutral.copy()
        for k, w in items:
            P += w * (lo.shapes[k] - lo.neutral)
        return P

    def geometry(self, controls: dict) -> ImportedGeometry:
        """The expression with these weights (shape name -> weight)."""
        weights = self._check(controls)
        m = self._mesh
        smooth = self._sub.apply(self._coarse(weights))
        fn_s = m.face_normals(smooth, self.neutral_vertices, self._neutral_face_normals)
        ns = m.vertex_normals(fn=fn_s)
        wc = drive_controls(weights, self._drives)
        h = self._detail.vertices(weights, wc)
        detailed = smooth + h[:, None] * ns
        nd = m.vertex_normals(fn=m.face_normals(detailed, smooth, fn_s)) if np.any(h) else ns
        return ImportedGeometry(self, dict(weights), wc, smooth, detailed, ns, nd, h)

    def geometries(self, expressions: dict, workers: int = 2):
        """Yield (name, geometry) with the UV maps computed, in order."""
        from concurrent.futures import ThreadPoolExecutor

        def one(item):
            name, controls = item
            g = self.geometry(controls)
            _ = (g.height_uv, g.normals_smooth_uv, g.normals_detailed_uv)   # computed here
            return name, g
        if workers <= 1:
            yield from map(one, expressions.items())
            return
        with ThreadPoolExecutor(workers) as pool:
            yield from pool.map(one, expressions.items())

    def _uv_normals(self, normals: np.ndarray) -> np.ndarray:
        T = self.texture_size
        n = sample_vertices(normals, self._tv, self._bary)
        n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-20)
        n[~self.uv_mask.ravel()] = 0.0
        return n.reshape(T, T, 3)

    def wrinkle_height_at(self, controls: dict, uv: np.ndarray) -> np.ndarray:
        """The wrinkle height (mm) of an expression at UV points (N, 2) (0 off the mesh)."""
        weights = self._check(controls)
        wc = drive_controls(weights, self._drives)
        uv = np.asarray(uv, np.float64).reshape(-1, 2)
        if isinstance(self._detail, MapWrinkles):
            from .texels import bilinear
            return bilinear(self._detail.map_of(weights), uv)
        f, b = locate_uv(self.uv, self.faces, uv)
        ok = f >= 0
        P = np.einsum("nk,nkc->nc", b, self.neutral_vertices[self.faces[np.maximum(f, 0)]])
        mx, my = self.package.material(uv, P)
        qx, qy = anatomy.rest_map(mx, my)
        from ..head import wrinkles
        return np.where(ok, wrinkles.height(self._detail.lines, wc, qx, qy), 0.0)

    def wrinkle_regions_uv(self) -> dict:
        return self._detail.regions()

    def generic_head(self) -> tuple[TriMesh, np.ndarray]:
        """The generic head (generic.py) and its marker vertices (the subject's marker vertices:
        both meshes share the package's coarse vertices and UVs)."""
        mesh, _ = self.package.generic
        return (TriMesh(mesh.vertices.copy(), mesh.faces.copy(), mesh.uv.copy()),
                np.asarray(self.marker_vertices, np.int64).copy())

    def description(self) -> dict:
        """What capture.json says about this head (extra.head)."""
        d = self.package.description()
        d.update({"resolution": self.resolution, "identity_seed": self.paint_seed,
                  "vertices": len(self.uv), "faces": len(self.faces),
                  "vertices_added_by_subdivision": self._sub.n_new,
                  "subdivision": f"edges over the face at most "
                                 f"{EDGE_RULES[self.resolution].edge_face:g} mm in every "
                                 "expression (Phong-curved midpoints, imported UVs kept)",
                  "texture_size": self.texture_size, "wrinkles": self._detail.kind})
        if isinstance(self._detail, HarnessWrinkles):     # say which expressions stay smooth
            d["expressions_without_wrinkle_drive"] = [
                e for e, w in self.package.all_weights().items()
                if not drive_controls(w, self._drives)]
        return d


def marker_transfer(material_of_vertices, face: np.ndarray) -> np.ndarray:
    """Vertex (among ``face``, indices) nearest in material coordinates to each standard
    landmark: (M,) int64."""
    from scipy.spatial import cKDTree
    mx, my = material_of_vertices
    idx = np.flatnonzero(face)
    _, k = cKDTree(np.stack([mx[idx], my[idx]], 1)).query(landmarks())
    return idx[k].astype(np.int64)


__all__ = ["ImportedGeometry", "ImportedHead", "fill_uncovered"]
