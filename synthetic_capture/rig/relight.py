"""A one-camera renderer for validation: re-render a mesh under lights the method never saw.

Built once per mesh topology and camera; new vertex positions, albedo, normal maps and light
poses go through ``mi.traverse`` (no scene reload). With ``lights=n`` the scene holds n
projectors and one render returns the image under each (multilight.py: one camera ray per
sample shaded under every light, instead of n renders). With ``normal_map=True`` the mesh is
shaded through Mitsuba's ``normalmap`` BSDF (without its shadowing function), whose texels are
the tangent-space encoding of :mod:`facedetail.geometry.tangent_space`
(``encode_tangent_normals(world_to_tangent_normal_map(...), np.float32)``).
"""

from __future__ import annotations

import numpy as np

from facedetail.formats.mesh_io import vertex_normals
from facedetail.geometry.cameras import Camera

from .config import LightConfig, ReflectanceConfig
from .scene import MeshScene, Surface

VIEW = "view"


def projector(position_mm, target_mm, *, fov_deg: float = 30.0, intensity: float = 1.0e6,
              up=(0.0, 1.0, 0.0)) -> LightConfig:
    """A projector light at ``position_mm`` aimed at ``target_mm`` (see config.LightConfig)."""
    return LightConfig(tuple(map(float, position_mm)), tuple(map(float, target_mm)),
                       tuple(map(float, up)), float(fov_deg), float(intensity), None)


class Relighter:
    """Render one mesh from one camera under one projector.

    camera : Camera; vertices (V, 3) mm, faces (F, 3), uv (V, 2); normals (V, 3) or None (area
    weighted from the vertices); albedo (T, T, 3) linear RGB; normal_map : True to shade
    through a tangent-space map (``encoded`` (T', T', 3), flat until set); light : LightConfig;
    ambient : uniform environment radiance; spp, sampler : sampling; reflectance : skin model;
    lights : how many projectors (each starts as ``light``; set_light(..., index=k) moves one).
    """

    def __init__(self, camera: Camera, vertices, faces, uv, albedo, light: LightConfig, *,
                 normals=None, normal_map: bool = False, encoded: np.ndarray | None = None,
                 ambient: float = 0.0, spp: int = 16, sampler: str = "multijitter",
                 reflectance: ReflectanceConfig = ReflectanceConfig(), lights: int = 1):
        self.faces = np.asarray(faces, np.int64)
        normals = vertex_normals(vertices, faces) if normals is None else normals
        self._scene = MeshScene({VIEW: camera}, self.faces, uv, vertices, normals, albedo, light,
                                ambient=ambient, surface=Surface(reflectance, normal_map),
                                normal_map=encoded, spp=spp, sampler=sampler, lights=lights)

    @property
    def camera(self) -> Camera:
        return self._scene.cameras[VIEW]

    def set_mesh(self, vertices, normals=None) -> None:
        """New vertex positions (V, 3) (same faces) and normals (V, 3) or None (recomputed)."""
        normals = vertex_normals(vertices, self.faces) if normals is None else normals
        self._scene.set_geometry(vertices, normals)

    def set_albedo(self, albedo) -> None:
        self._scene.set_albedo(albedo)

    def set_normal_map(self, encoded) -> None:
        """Tangent-space texels (T, T, 3) in [0, 1] (see facedetail.geometry.tangent_space)."""
        self._scene.set_normal_map(encoded)

    @property
    def n_lights(self) -> int:
        return len(self._scene.lights)

    def set_light(self, position_mm, target_mm, intensity: float | None = None,
                  index: int = 0) -> None:
        self._scene.set_light(position_mm, target_mm, intensity=intensity, index=index)

    def render(self, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Linear radiance (H, W, 3) float32 under the first light, and coverage (H, W)."""
        images, coverage = self.render_all(seed)
        return images[0], coverage

    def render_all(self, seed: int = 0) -> tuple[list[np.ndarray], np.ndarray]:
        """Linear radiance (H, W, 3) float32 under each light, in one pass, and coverage
        (H, W) float32."""
        return self._scene.render_lights(VIEW, seed)

    def render_truth(self) -> dict[str, np.ndarray]:
        """Pixel-centre AOVs of the current mesh: sh_normal, position, uv, albedo (raw)."""
        return self._scene.render_aov(VIEW)
