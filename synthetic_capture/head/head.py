"""make_head(seed, resolution) -> Head: one procedural subject with its exact ground truth."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np

from facedetail.errors import InputError
from facedetail.formats.mesh_io import TriMesh

from . import anatomy, coords, expressions, wrinkles
from .albedo import LAYERS, Canvas, paint_layers
from .identity import Identity, average_identity, sample_identity
from .layout import RESOLUTIONS, build_layout, face_mask
from .markers import (
    MARKER_COLOUR_LINEAR,
    MARKER_DIAMETER_MM,
    MARKER_IDS,
    landmarks,
    nearest_vertices,
)
from .mesh import UVMesh, rows_differ, sample_vertices
from .regions import label_map


@lru_cache(maxsize=None)
def _texels(resolution: str):
    """Per texel of a resolution's UV maps: its triangle's vertices (T*T, 3) int32 and
    barycentric weights (T*T, 3) float32 (cached on disk with the layout)."""
    from .cache import load_or_build
    from .layout import LAYOUT_SOURCES
    mesh = build_layout(resolution)
    T = RESOLUTIONS[resolution].texture_size

    def build():
        face, bary = mesh.texel_lookup(T)
        return {"tv": mesh.faces[face.ravel()].astype(np.int32), "bary": bary.reshape(-1, 3)}
    a = load_or_build(f"texels-{resolution}", build, LAYOUT_SOURCES)
    return a["tv"], a["bary"]


@lru_cache(maxsize=None)
def _canvas(T: int) -> Canvas:
    u, v = coords.texel_centres(T)
    return Canvas(coords.u_to_x(u), coords.v_to_y(v))


@lru_cache(maxsize=None)
def _coarse_canvas(T: int) -> Canvas:
    """Texel coordinates of a map REGIONAL_STEP times coarser, aligned with the (T, T) one when
    resized by bilinear interpolation (texel centres map onto texel centres)."""
    from .albedo import REGIONAL_STEP
    Tc = T // REGIONAL_STEP
    c = (np.arange(Tc) + 0.5) / Tc
    return Canvas(coords.u_to_x(c), coords.v_to_y(c))


@lru_cache(maxsize=None)
def _generic():
    mesh = build_layout("generic")
    ident = average_identity()
    mx, my = coords.u_to_x(mesh.uv[:, 0]), coords.v_to_y(mesh.uv[:, 1])
    P = anatomy.neutral_positions(mx, my, ident) * anatomy.world_scale(ident)
    mv = nearest_vertices(mesh.uv, _landmark_uv())
    return TriMesh(P, mesh.faces.copy(), mesh.uv.copy()), mv


TEMPLATE_REGIONS = ("brow", "lip", "eye")   # what the thesis annotates on its generic model


@lru_cache(maxsize=None)
def template_labels(T: int = 512) -> np.ndarray:
    """(T, T) uint8 region codes of the generic head (the average identity, not a subject): skin
    everywhere but its brows, lips and eyes (TEMPLATE_REGIONS), the regions the thesis marks
    on its template model. No markers, blemishes or scar: those belong to a subject. Row 0 is
    v = 0; the UV layout is shared by every head, so the map indexes any head's UVs."""
    _, masks = paint_layers(average_identity(), _canvas(T), [], None)
    return label_map({k: v for k, v in masks.items() if k in TEMPLATE_REGIONS}, T)


def _landmark_uv() -> np.ndarray:
    lm = landmarks()
    return np.stack([coords.x_to_u(lm[:, 0]), coords.y_to_v(lm[:, 1])], 1)


@lru_cache(maxsize=None)
def marker_uv() -> np.ndarray:
    """(M, 2) UV positions of the markers: the generic head's marker vertices."""
    mesh = build_layout("generic")
    return mesh.uv[nearest_vertices(mesh.uv, _landmark_uv())]


def _check_controls(controls) -> dict:
    try:
        return expressions.check_controls(controls)
    except ValueError as exc:
        field_, _, msg = str(exc).partition(": ")
        raise InputError(None, field_, msg) from None


@dataclass
class ExpressionGeometry:
    """One expression of a head. detailed, smooth : (V, 3) float64 mm (same vertices and faces as
    the head); the UV maps (computed on first use) are (T, T) float32 / (T, T, 3) float32 with
    row 0 at v = 0; controls : the activations used."""

    head: "Head" = field(repr=False)
    controls: dict
    smooth: np.ndarray
    detailed: np.ndarray
    normals_smooth: np.ndarray          # (V, 3) float64 unit vertex normals of ``smooth``
    normals_detailed: np.ndarray        # (V, 3) float64 of ``detailed``
    height: np.ndarray                  # (V,) float64 mm, detailed - smooth along normals_smooth

    @cached_property
    def height_uv(self) -> np.ndarray:
        """(T, T) float32 mm: the wrinkle height map, the same function as ``height`` sampled
        at the texel centres."""
        c = _canvas(self.head.texture_size)
        h = wrinkles.height(self.head.wrinkle_lines, self.controls, c.qx, c.qy, bins=c.bins)
        T = self.head.texture_size
        return h.reshape(T, T).astype(np.float32)

    @cached_property
    def normals_detailed_uv(self) -> np.ndarray:
        """(T, T, 3) float32 world-space unit normals of the detailed mesh in UV space
        (barycentric interpolation of the vertex normals, renormalised)."""
        return self.head._uv_normals(self.normals_detailed, self.normals_smooth, self.normals_smooth_uv)

    @cached_property
    def normals_smooth_uv(self) -> np.ndarray:
        """(T, T, 3) float32 world-space unit normals of the wrinkle-free mesh in UV space."""
        h = self.head
        return h._uv_normals(self.normals_smooth, h._neutral_normals, h._neutral_normals_uv)

    @property
    def uv_mask(self) -> np.ndarray:
        """(T, T) bool: texels covered by the mesh's UV layout (all: it covers the UV square)."""
        return self.head.uv_mask

    @property
    def marker_positions(self) -> np.ndarray:
        """(M, 3) float64 mm: the markers' true positions (vertices of the detailed mesh)."""
        return self.detailed[self.head.marker_vertices]

    def mesh(self, detailed: bool = True) -> TriMesh:
        return TriMesh(self.detailed if detailed else self.smooth, self.head.faces, self.head.uv)


class Head:
    """A procedural subject (see make_head): seed, resolution, identity;
    faces (F, 3) int64, uv (V, 2), neutral_vertices (V, 3) mm, face_vertex_mask (V,) bool (the
    face region the scan density covers); texture_size T, albedo_layers, albedo(), labels;
    marker_ids, marker_vertices, marker_colour_linear, marker_diameter_mm; geometry(controls),
    geometries(expressions); wrinkle_lines, wrinkle_height_at(), wrinkle_regions_uv();
    generic_head()."""

    def __init__(self, seed: int, resolution: str):
        self.seed = int(seed)
        self.resolution = resolution
        self.identity: Identity = sample_identity(self.seed)
        self._mesh: UVMesh = build_layout(resolution)
        self.texture_size: int = RESOLUTIONS[resolution].texture_size
        self.faces: np.ndarray = self._mesh.faces
        self.uv: np.ndarray = self._mesh.uv
        mx, my = coords.u_to_x(self.uv[:, 0]), coords.v_to_y(self.uv[:, 1])
        self._rest = expressions.Rest.build(mx, my, self.identity)
        self.scale = anatomy.world_scale(self.identity)
        self.neutral_vertices: np.ndarray = self._rest.neutral * self.scale
        # the face (forehead to chin, ear to ear) minus the inside of the mouth slit
        self.face_vertex_mask: np.ndarray = face_mask(mx, my) & (anatomy.MOUTH.inside_depth(mx, my) <= 0.0)
        self.wrinkle_lines = wrinkles.identity_lines(self.identity)
        self.marker_ids = MARKER_IDS
        self.marker_vertices = nearest_vertices(self.uv, marker_uv())
        self.marker_colour_linear = MARKER_COLOUR_LINEAR.copy()
        self.marker_diameter_mm = MARKER_DIAMETER_MM
        self.uv_mask = np.ones((self.texture_size, self.texture_size), bool)

    # --- albedo ----------------------------------------------------------------------------
    @cached_property
    def _painted(self):
        T = self.texture_size
        return paint_layers(self.identity, _canvas(T), self._marker_discs(),
                            _coarse_canvas(T) if T >= 512 else None)

    @property
    def albedo_layers(self) -> dict:
        """Layer name -> (T, T, 3) float32 additive linear-RGB contribution (albedo.LAYERS)."""
        return self._painted[0]

    @cached_property
    def labels(self) -> np.ndarray:
        """(T, T) uint8 region codes (REGION_CODES) in UV space."""
        return label_map(self._painted[1], self.texture_size, self.uv_mask)

    def albedo(self, disable: tuple = ()) -> np.ndarray:
        """(T, T, 3) float32 linear RGB in [0, 1]: the sum of the layers not disabled."""
        unknown = [d for d in disable if d not in LAYERS]
        if unknown:
            raise InputError(None, "disable", f"unknown albedo layer(s) {unknown}; expected some of {', '.join(LAYERS)}")
        out = np.zeros((self.texture_size, self.texture_size, 3), np.float32)
        for name in LAYERS:
            if name not in disable:
                out += self.albedo_layers[name]
        return np.clip(out, 0.0, 1.0)

    def _marker_discs(self):
        """Texels (flat indices) and coverage of each marker disc on the neutral surface."""
        T = self.texture_size
        c = _canvas(T)
        r = 0.5 * self.marker_diameter_mm
        out = []
        for vi in self.marker_vertices:
            u0, v0 = self.uv[vi]
            centre = self.neutral_vertices[vi]
            # texels within a UV window a little larger than the disc
            du = np.array([[u0 + 1e-3, v0], [u0, v0 + 1e-3]])
            P = self._neutral_at(du)
            su = np.linalg.norm(P[0] - centre) / 1e-3
            sv = np.linalg.norm(P[1] - centre) / 1e-3
            cu, cv = int(np.ceil(1.6 * r / su * T)) + 2, int(np.ceil(1.6 * r / sv * T)) + 2
            col0, row0 = int(u0 * T), int(v0 * T)
            cols = np.arange(max(col0 - cu, 0), min(col0 + cu + 1, T))
            rows = np.arange(max(row0 - cv, 0), min(row0 + cv + 1, T))
            idx = (rows[:, None] * T + cols[None, :]).ravel()
            Pt = anatomy.neutral_positions(c.mx[idx], c.my[idx], self.identity) * self.scale
            d = np.linalg.norm(Pt - centre, axis=1)
            pix = 0.5 * (su + sv) / T
            cov = np.clip((r - d) / pix + 0.5, 0.0, 1.0)
            out.append((idx[cov > 0], cov[cov > 0]))
        return out

    # --- analytic truth at arbitrary UV points --------------------------------------------
    def wrinkle_height_at(self, controls: dict, uv: np.ndarray) -> np.ndarray:
        """The wrinkle height (mm) of an expression at UV points (N, 2): the function that both
        the mesh displacement and height_uv sample."""
        controls = _check_controls(controls)
        uv = np.asarray(uv, np.float64).reshape(-1, 2)
        qx, qy = anatomy.rest_map(coords.u_to_x(uv[:, 0]), coords.v_to_y(uv[:, 1]))
        return wrinkles.height(self.wrinkle_lines, controls, qx, qy)

    def wrinkle_regions_uv(self) -> dict:
        """Family name -> (T, T) bool: the texels where that wrinkle family may be non-zero."""
        c = _canvas(self.texture_size)
        T = self.texture_size
        return {f.name: wrinkles.in_region(f, c.qx, c.qy).reshape(T, T) for f in wrinkles.FAMILIES}

    def _neutral_at(self, uv: np.ndarray) -> np.ndarray:
        mx, my = coords.u_to_x(uv[:, 0]), coords.v_to_y(uv[:, 1])
        return anatomy.neutral_positions(mx, my, self.identity) * self.scale

    # --- geometry --------------------------------------------------------------------------
    def geometry(self, controls: dict) -> ExpressionGeometry:
        """The expression with these controls (name in CONTROLS -> activation in [0, 1])."""
        controls = _check_controls(controls)
        m = self._mesh
        smooth = expressions.positions(self._rest, controls, self.identity) * self.scale
        fn_s = m.face_normals(smooth, self.neutral_vertices, self._neutral_face_normals)
        ns = m.vertex_normals(fn=fn_s)
        h = wrinkles.height(self.wrinkle_lines, controls, self._rest.qx, self._rest.qy,
                            bins=self._rest.bins)
        detailed = smooth + h[:, None] * ns
        nd = m.vertex_normals(fn=m.face_normals(detailed, smooth, fn_s)) if np.any(h) else ns
        return ExpressionGeometry(self, dict(controls), smooth, detailed, ns, nd, h)

    @cached_property
    def _neutral_face_normals(self) -> np.ndarray:
        return self._mesh.face_normals(self.neutral_vertices)

    @cached_property
    def _neutral_normals(self) -> np.ndarray:
        return self._mesh.vertex_normals(fn=self._neutral_face_normals)

    @cached_property
    def _neutral_normals_uv(self) -> np.ndarray:
        return self._uv_normals(self._neutral_normals)

    def geometries(self, expressions: dict, workers: int = 2):
        """Yield (name, ExpressionGeometry) for each name -> controls of ``expressions``, in
        order, with their UV maps computed, ``workers`` at a time (numpy runs the heavy parts
        outside the interpreter lock, so threads use the cores)."""
        from concurrent.futures import ThreadPoolExecutor
        self._neutral_normals_uv                     # shared by all: compute them once, first
        _canvas(self.texture_size)

        def one(item):
            name, controls = item
            g = self.geometry(controls)
            g.height_uv, g.normals_smooth_uv, g.normals_detailed_uv
            return name, g

        if workers <= 1:
            yield from map(one, expressions.items())
            return
        with ThreadPoolExecutor(workers) as pool:
            yield from pool.map(one, expressions.items())

    def _uv_normals(self, normals: np.ndarray, base: np.ndarray | None = None,
                    base_uv: np.ndarray | None = None) -> np.ndarray:
        """UV map (T, T, 3) float32 of vertex normals (V, 3); where they equal ``base``, the
        texels are copied from ``base_uv`` (the same interpolation, done before)."""
        tv, bary = _texels(self.resolution)
        T = self.texture_size
        if base is None:
            n = sample_vertices(normals, tv, bary)
            n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-20)
            return n.reshape(T, T, 3)
        changed = rows_differ(normals, base)
        out = base_uv.copy()
        if not np.any(changed):
            return out
        # only the texels of triangles with a changed vertex: find their UV box first
        f = self.faces
        fc = f[changed[f[:, 0]] | changed[f[:, 1]] | changed[f[:, 2]]]
        uvc = self.uv[fc.ravel()]
        r0, r1 = int(np.floor(uvc[:, 1].min() * T)), int(np.ceil(uvc[:, 1].max() * T)) + 1
        c0, c1 = int(np.floor(uvc[:, 0].min() * T)), int(np.ceil(uvc[:, 0].max() * T)) + 1
        r0, c0, r1, c1 = max(r0, 0), max(c0, 0), min(r1, T), min(c1, T)
        win = (np.arange(r0, r1)[:, None] * T + np.arange(c0, c1)[None, :]).ravel()
        tw = tv[win]
        sel = win[changed[tw[:, 0]] | changed[tw[:, 1]] | changed[tw[:, 2]]]
        n = sample_vertices(normals, tv[sel], bary[sel])
        n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-20)
        out.reshape(-1, 3)[sel] = n
        return out

    def generic_head(self) -> tuple[TriMesh, np.ndarray]:
        """The generic head the method deforms: the average identity (not this subject) on the
        coarse 'generic' mesh, same UV layout, neutral, no wrinkles; and its marker vertices."""
        mesh, mv = _generic()
        return TriMesh(mesh.vertices.copy(), mesh.faces.copy(), mesh.uv.copy()), mv.copy()


def make_head(seed: int, resolution: str = "default") -> Head:
    """A procedural head from an identity seed. resolution: "default" (scan density, edges at most
    0.5 mm over the face) or "tiny" (for tests). Same seed and resolution, same arrays."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(None, "seed", f"expected a non-negative integer, got {seed!r}")
    if resolution not in ("default", "tiny"):
        raise InputError(None, "resolution", f"expected 'default' or 'tiny', got {resolution!r}")
    return Head(int(seed), resolution)
