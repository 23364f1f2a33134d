"""An analytic head for the rig's self-tests: a UV sphere with painted markers and wrinkles.

It has the attributes and methods of ``synthetic_capture.head.Head`` (faces, uv,
neutral_vertices, texture_size, albedo_layers, albedo(), labels, marker_vertices,
marker_colour_linear, marker_diameter_mm, geometry(controls), generic_head()), and
``make_head`` / ``PRESETS`` like the head package, so the whole capture can run on it, and its
answers are known in closed form: the surface is a sphere of radius R (mm) centred at the
origin, looking along +Z; the markers are discs of known diameter centred on mesh vertices.

UV layout: u = 0.5 + φ / 2π (azimuth φ from +Z towards +X), v = 0.5 + λ / π (latitude λ),
so the face centre (0, 0, R) is at uv (0.5, 0.5); the seam is at the back.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from facedetail.formats.mesh_io import TriMesh, vertex_normals
from facedetail.geometry.surface_maps import uv_attribute, uv_texel_grid

REGION_CODES = {"background": 0, "skin": 1, "brow": 2, "lip": 3, "eye": 4, "marker": 5,
                "blemish": 6}
SKIN = np.array([0.62, 0.45, 0.37])
MARKER_BLUE = np.array([0.03, 0.08, 0.55])
# Marker centres (latitude, azimuth) in degrees, on the front of the sphere.
MARKER_GRID = [(lat, az) for lat in (-30.0, -10.0, 10.0, 30.0) for az in (-30.0, 0.0, 30.0)]
RESOLUTIONS = {"tiny": ((96, 48), 256), "default": ((512, 256), 2048)}


def sphere_point(u, v, radius: float) -> np.ndarray:
    """The sphere's point at (u, v), (..., 3)."""
    phi = 2 * np.pi * (np.asarray(u) - 0.5)
    lat = np.pi * (np.asarray(v) - 0.5)
    return radius * np.stack([np.cos(lat) * np.sin(phi), np.sin(lat),
                              np.cos(lat) * np.cos(phi)], axis=-1)


def uv_sphere(radius: float, n_u: int, n_v: int) -> TriMesh:
    """A UV sphere with (n_u + 1)(n_v + 1) vertices (seam and pole vertices duplicated, so each
    vertex has one uv), without the zero-area triangles at the poles."""
    u, v = np.meshgrid(np.arange(n_u + 1) / n_u, np.arange(n_v + 1) / n_v)
    uv = np.stack([u.ravel(), v.ravel()], axis=1)
    verts = sphere_point(uv[:, 0], uv[:, 1], radius)
    i, j = np.meshgrid(np.arange(n_u), np.arange(n_v))
    a = (j * (n_u + 1) + i).ravel()
    b, c = a + 1, a + n_u + 1
    d = c + 1
    jj = j.ravel()
    lower = np.stack([a, b, d], axis=1)[jj > 0]          # degenerate at the south pole row
    upper = np.stack([a, d, c], axis=1)[jj < n_v - 1]    # degenerate at the north pole row
    return TriMesh(verts, np.concatenate([lower, upper]).astype(np.int64), uv)


@dataclass
class ExpressionGeometry:
    detailed: np.ndarray
    smooth: np.ndarray
    height_uv: np.ndarray
    normals_detailed_uv: np.ndarray
    normals_smooth_uv: np.ndarray
    uv_mask: np.ndarray
    normals_detailed: np.ndarray     # (V, 3) unit vertex normals of ``detailed``
    normals_smooth: np.ndarray       # (V, 3) of ``smooth``
    controls: dict = field(default_factory=dict)


class SphereHead:
    """A UV-sphere head of radius ``radius`` mm (see the module docstring).

    Controls: ``inner_brow_raiser`` raises forehead wrinkles (horizontal ridges, height
    amplitude ``wrinkle_mm``, wavelength ``wavelength_mm``); ``jaw_drop`` stretches the lower
    half downwards (a smooth deformation); ``lip_corner_puller`` widens the lower face.
    """

    def __init__(self, seed: int = 0, resolution: str = "tiny", *, radius: float = 90.0,
                 segments: tuple[int, int] | None = None, texture_size: int | None = None,
                 wrinkle_mm: float = 0.6, wavelength_mm: float = 8.0,
                 marker_diameter_mm: float = 4.0):
        (n_u, n_v), tex = RESOLUTIONS[resolution]
        n_u, n_v = segments or (n_u, n_v)
        self.seed, self.resolution = int(seed), resolution
        self.radius = float(radius)
        self.wrinkle_mm, self.wavelength_mm = float(wrinkle_mm), float(wavelength_mm)
        mesh = uv_sphere(self.radius, n_u, n_v)
        self.faces, self.uv, self.neutral_vertices = mesh.faces, mesh.uv, mesh.vertices
        self.texture_size = int(texture_size or tex)
        self.marker_ids = tuple(f"m{k:02d}" for k in range(len(MARKER_GRID)))
        self.marker_vertices = self._nearest_vertices(self.uv)
        self.marker_colour_linear = MARKER_BLUE.copy()
        self.marker_diameter_mm = float(marker_diameter_mm)
        self._segments = (n_u, n_v)
        self._paint(np.random.default_rng(seed))
        self._raster = None  # texel -> triangle, computed on the first geometry() call

    # -- texture -------------------------------------------------------------------------

    def _texel_uv(self):
        c = (np.arange(self.texture_size) + 0.5) / self.texture_size
        return np.meshgrid(c, c)  # u (columns), v (rows)

    def _nearest_vertices(self, uv: np.ndarray) -> np.ndarray:
        want = np.array([[0.5 + az / 360.0, 0.5 + lat / 180.0] for lat, az in MARKER_GRID])
        return np.array([int(np.argmin(((uv - w) ** 2).sum(1))) for w in want], np.int64)

    def _ink(self, sub: int = 4) -> np.ndarray:
        """Marker coverage per texel, (T, T) in [0, 1]: the fraction of sub × sub samples of the
        texel whose sphere point lies within diameter / 2 of a marker vertex (3D distance)."""
        T, r = self.texture_size, 0.5 * self.marker_diameter_mm
        ink = np.zeros((T, T))
        for k in self.marker_vertices:
            u0, v0 = self.uv[k]
            lat = np.pi * (v0 - 0.5)
            du = r / (2 * np.pi * self.radius * max(np.cos(lat), 0.05)) + 2.0 / T
            dv = r / (np.pi * self.radius) + 2.0 / T
            c0, c1 = max(int((u0 - du) * T), 0), min(int((u0 + du) * T) + 1, T)
            r0, r1 = max(int((v0 - dv) * T), 0), min(int((v0 + dv) * T) + 1, T)
            o = (np.arange(sub) + 0.5) / sub
            us = ((np.arange(c0, c1)[:, None] + o).ravel()) / T
            vs = ((np.arange(r0, r1)[:, None] + o).ravel()) / T
            uu, vv = np.meshgrid(us, vs)
            d = np.linalg.norm(sphere_point(uu, vv, self.radius) - self.neutral_vertices[k],
                               axis=-1)
            cover = (d <= r).reshape(r1 - r0, sub, c1 - c0, sub).mean(axis=(1, 3))
            ink[r0:r1, c0:c1] = np.maximum(ink[r0:r1, c0:c1], cover)
        return ink

    def _paint(self, rng: np.random.Generator) -> None:
        T = self.texture_size
        ink = self._ink()
        u, v = self._texel_uv()
        lat = np.degrees(np.pi * (v - 0.5))
        az = np.degrees(2 * np.pi * (u - 0.5))
        brow = (np.abs(lat - 22.0) < 3.0) & (np.abs(az) < 35.0)
        phase = rng.uniform(0, 2 * np.pi, 2)
        regional = 0.04 * np.sin(np.radians(az) * 3 + phase[0]) * np.cos(np.radians(lat) * 2
                                                                           + phase[1])
        base = np.broadcast_to(SKIN, (T, T, 3)).astype(np.float32)
        brow_layer = np.where(brow[..., None], -0.6 * SKIN, 0.0)
        skin = base + regional[..., None] + brow_layer
        self.albedo_layers = {
            "base": base,
            "regional": (regional[..., None] * np.ones(3)).astype(np.float32),
            "brow": brow_layer.astype(np.float32),
            "marker": (ink[..., None] * (MARKER_BLUE - skin)).astype(np.float32),
        }
        labels = np.full((T, T), REGION_CODES["skin"], np.uint8)
        labels[brow] = REGION_CODES["brow"]
        labels[ink >= 0.5] = REGION_CODES["marker"]
        self.labels = labels

    def albedo(self, disable: tuple[str, ...] = ()) -> np.ndarray:
        """Composited albedo, (T, T, 3) float32 linear RGB in [0, 1]."""
        out = sum(a for k, a in self.albedo_layers.items() if k not in disable)
        return np.clip(out, 0.0, 1.0).astype(np.float32)

    # -- geometry ------------------------------------------------------------------------

    def _height(self, uv: np.ndarray, strength: float) -> np.ndarray:
        """Wrinkle height (mm) at uv (..., 2): horizontal ridges on the forehead."""
        lat = np.pi * (uv[..., 1] - 0.5)
        az = 2 * np.pi * (uv[..., 0] - 0.5)
        s = self.radius * lat  # arc length along the meridian, mm
        window = (np.exp(-((np.degrees(lat) - 40.0) / 9.0) ** 2)
                  * np.exp(-(np.degrees(az) / 25.0) ** 2))
        return strength * self.wrinkle_mm * window * np.sin(2 * np.pi * s / self.wavelength_mm)

    def _smooth(self, c: dict) -> np.ndarray:
        p = self.neutral_vertices.copy()
        t = p[:, 1] / self.radius
        p[:, 1] += 0.12 * self.radius * c.get("jaw_drop", 0.0) * -np.minimum(t, 0.0) ** 2
        widen = 0.06 * c.get("lip_corner_puller", 0.0) * np.exp(-((t + 0.35) / 0.3) ** 2)
        p[:, 0] *= 1.0 + widen
        return p

    def geometry(self, controls: dict[str, float]) -> ExpressionGeometry:
        c = {k: float(v) for k, v in controls.items()}
        smooth = self._smooth(c)
        n_s = vertex_normals(smooth, self.faces)
        strength = c.get("inner_brow_raiser", 0.0)
        detailed = smooth + self._height(self.uv, strength)[:, None] * n_s
        n_d = vertex_normals(detailed, self.faces)
        if self._raster is None:
            self._raster = uv_texel_grid(self.uv, self.faces, self.texture_size)
        mask = self._raster[0] >= 0
        u, v = self._texel_uv()
        height = np.where(mask, self._height(np.stack([u, v], -1), strength), 0.0)
        return ExpressionGeometry(detailed, smooth, height.astype(np.float32),
                                  _unit_map(uv_attribute(n_d, self.faces, self._raster)[0], mask),
                                  _unit_map(uv_attribute(n_s, self.faces, self._raster)[0], mask),
                                  mask, n_d, n_s, dict(c))

    def generic_head(self) -> tuple[TriMesh, np.ndarray]:
        """A coarser sphere with the same UV layout and its marker vertices."""
        n_u, n_v = self._segments
        mesh = uv_sphere(self.radius * 0.97, max(n_u // 2, 8), max(n_v // 2, 4))
        return mesh, self._nearest_vertices(mesh.uv)


def _unit_map(n: np.ndarray, mask: np.ndarray) -> np.ndarray:
    n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    return np.where(mask[..., None], n, 0.0).astype(np.float32)


@dataclass(frozen=True)
class Preset:
    resolution: str
    neutral: str
    expressions: dict
    held_out: dict
    identities: tuple = (0, 1)


PRESETS = {
    name: Preset(name, "neutral",
                 {"neutral": {}, "brows_up": {"inner_brow_raiser": 1.0},
                  "jaw_open": {"jaw_drop": 1.0, "lip_corner_puller": 0.5}},
                 {"mixed": {"inner_brow_raiser": 0.5, "jaw_drop": 0.4}})
    for name in RESOLUTIONS
}


def make_head(seed: int, resolution: str = "default") -> SphereHead:
    return SphereHead(seed, resolution)



def grid_plane(half_size_mm: float, n: int, z_mm: float = 0.0) -> TriMesh:
    """A square plane at z = z_mm facing +Z, (n + 1)² vertices, uv = (x, y) mapped to [0, 1]."""
    c = np.linspace(-half_size_mm, half_size_mm, n + 1)
    x, y = np.meshgrid(c, c)
    verts = np.stack([x.ravel(), y.ravel(), np.full(x.size, z_mm)], axis=1)
    uv = np.stack([(x.ravel() / half_size_mm + 1) / 2, (y.ravel() / half_size_mm + 1) / 2], 1)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * (n + 1) + i).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 2], 1),
                            np.stack([a, a + n + 2, a + n + 1], 1)])
    return TriMesh(verts, faces.astype(np.int64), uv)
