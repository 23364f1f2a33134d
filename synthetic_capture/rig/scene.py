"""One Mitsuba scene per mesh, built once and then updated through ``mi.traverse``.

The scene holds one textured triangle mesh (the head), one projector, an optional uniform
ambient environment, and one RGB sensor per camera (box filter: deterministic). Per-pixel truth
is rendered from separate AOV sensors that sample exactly the pixel centres (a stratified
sampler without jitter at 1 spp). Rebuilding with ``mi.load_dict`` recompiles kernels and leaks
memory (docs/design.md §7), so everything that changes between renders (vertex positions and normals,
the light's pose and intensity, textures) is set through the scene's parameters instead.

We always pass vertex normals: Mitsuba's own recomputation is one of the kernels that abort on
old LLVMs, and the truth must know exactly which normals shaded the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from facedetail.geometry.cameras import Camera

from .camera_convert import to_mitsuba
from .config import LightConfig, ReflectanceConfig
from .mitsuba_env import mitsuba
from .projector import mitsuba_scale

MESH = "head"
AOVS = "normal:sh_normal,position:position,uv:uv,albedo:albedo"


@dataclass(frozen=True)
class Surface:
    """What the mesh is made of: the reflectance model, and whether a tangent-space normal map
    (Mitsuba ``normalmap``, texel (x, y, z) in the shading frame encoded as (n + 1) / 2) is on."""

    reflectance: ReflectanceConfig = ReflectanceConfig()
    normal_map: bool = False


def _texture(mi, data: np.ndarray) -> dict:
    return {"type": "bitmap", "data": mi.TensorXf(np.ascontiguousarray(data, np.float32)),
            "raw": True, "wrap_mode": "clamp"}


def bsdf_dict(mi, surface: Surface, albedo: np.ndarray, normal_map: np.ndarray | None) -> dict:
    """The mesh's BSDF. albedo : (T, T, 3) linear RGB; normal_map : (T', T', 3) encoded or None."""
    r = surface.reflectance
    if r.model == "specular":
        bsdf = {"type": "principled", "base_color": _texture(mi, albedo),
                "roughness": r.roughness, "specular": r.specular, "metallic": 0.0}
    else:  # lambert, and soft (Lambertian on softened normals, see soft_normals.py)
        bsdf = {"type": "diffuse", "reflectance": _texture(mi, albedo)}
    if surface.normal_map:
        flat = np.full((4, 4, 3), (0.5, 0.5, 1.0), np.float32)
        bsdf = {"type": "normalmap", "use_shadowing_function": False,
                "normalmap": _texture(mi, flat if normal_map is None else normal_map),
                "bsdf": bsdf}
    return bsdf


def sensor_dict(mi, cam: Camera, sampler: dict) -> dict:
    m = to_mitsuba(cam)
    return {"type": "perspective", "fov": m["fov"], "fov_axis": "x",
            "principal_point_offset_x": m["principal_point_offset_x"],
            "principal_point_offset_y": m["principal_point_offset_y"],
            "near_clip": 1.0, "far_clip": 1.0e5,
            "to_world": mi.ScalarTransform4f(m["to_world"]),
            "film": {"type": "hdrfilm", "width": cam.width, "height": cam.height,
                     "rfilter": {"type": "box"}, "pixel_format": "rgba",
                     "sample_border": False},
            "sampler": sampler}


def _light_transform(mi, position, target, up):
    return mi.ScalarTransform4f().look_at(origin=[float(x) for x in position],
                                          target=[float(x) for x in target],
                                          up=[float(x) for x in up])


def projector_dict(mi, light: LightConfig, pattern: np.ndarray | None) -> dict:
    d = {"type": "projector", "fov": light.fov_deg, "scale": mitsuba_scale(light.intensity),
         "to_world": _light_transform(mi, light.position_mm, light.target_mm, light.up)}
    if pattern is not None:
        d["irradiance"] = _texture(mi, pattern)
    return d


def _light_key(index: int) -> str:
    """The scene's name of projector ``index``: ``light``, then ``light1``, ``light2``..."""
    return "light" if index == 0 else f"light{index}"


def mesh_object(mi, faces: np.ndarray, uv: np.ndarray, vertices: np.ndarray,
                normals: np.ndarray, bsdf: dict):
    """A ``mi.Mesh`` filled from numpy arrays (vertex order kept)."""
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    mesh = mi.Mesh(MESH, len(vertices), len(faces), has_vertex_normals=True,
                   has_vertex_texcoords=True, props=props)
    p = mi.traverse(mesh)
    p["faces"] = mi.UInt32(np.ascontiguousarray(faces, np.uint32).ravel())
    p["vertex_positions"] = mi.Float(np.ascontiguousarray(vertices, np.float32).ravel())
    p["vertex_normals"] = mi.Float(np.ascontiguousarray(normals, np.float32).ravel())
    p["vertex_texcoords"] = mi.Float(np.ascontiguousarray(uv, np.float32).ravel())
    p.update()
    return mesh


class MeshScene:
    """A scene with one mesh, one projector, optional ambient light and named cameras.

    cameras : dict view -> Camera; faces (F, 3) int; uv (V, 2); vertices, normals (V, 3) mm;
    albedo (T, T, 3) linear RGB (row 0 is v = 0); light : LightConfig; ambient : radiance of a
    uniform environment (>= 0; hidden from the cameras, shadowed by the mesh); spp, sampler:
    the RGB sensors' sampling. ``pattern`` : (H, W, 3) projected image or None (uniform).
    ``lights`` : how many projectors (all as ``light`` until set_light moves one):
    render_lights renders the image under each in one pass (multilight.py); render_rgb (Mitsuba's
    ``direct``, which picks one emitter per sample) renders them all at once.
    """

    def __init__(self, cameras: dict[str, Camera], faces, uv, vertices, normals, albedo,
                 light: LightConfig, *, ambient: float = 0.0, surface: Surface = Surface(),
                 normal_map: np.ndarray | None = None, pattern: np.ndarray | None = None,
                 spp: int = 16, sampler: str = "multijitter", lights: int = 1):
        mi = self.mi = mitsuba()
        self.cameras = dict(cameras)
        self.spp = int(spp)
        self.lights = [light] * int(lights)
        self.n_vertices = len(vertices)
        mesh = mesh_object(mi, faces, uv, vertices, normals,
                           bsdf_dict(mi, surface, albedo, normal_map))
        scene = {"type": "scene", MESH: mesh,
                 "integrator": {"type": "direct", "hide_emitters": True},
                 **{_light_key(k): projector_dict(mi, light, pattern)
                    for k in range(len(self.lights))}}
        if ambient > 0:
            scene["ambient"] = {"type": "constant",
                                "radiance": {"type": "rgb", "value": float(ambient)}}
        rgb_sampler = {"type": sampler, "sample_count": self.spp}
        self._sensor_index = {}
        for i, (view, cam) in enumerate(self.cameras.items()):
            scene[f"sensor_{i}"] = sensor_dict(mi, cam, rgb_sampler)
            self._sensor_index[view] = i
        self.scene = mi.load_dict(scene)
        self.params = mi.traverse(self.scene)
        centre = {"type": "stratified", "sample_count": 1, "jitter": False}
        self._aov_sensors = {v: mi.load_dict(sensor_dict(mi, c, centre))
                             for v, c in self.cameras.items()}
        self._aov = mi.load_dict({"type": "aov", "aovs": AOVS})
        self._aov_names = self._aov.aov_names()
        keys = list(self.params.keys())
        self._albedo_key = next(k for k in keys if k.endswith(("reflectance.data",
                                                               "base_color.data")))
        self._normal_map_key = next((k for k in keys if k.endswith("normalmap.data")), None)
        self._pattern_key = next((k for k in keys if k.endswith("irradiance.data")), None)
        self._multilight = None       # the one-pass integrator, built at the first render_lights

    @property
    def light(self) -> LightConfig:
        """The first projector's pose and intensity."""
        return self.lights[0]

    # -- updates -----------------------------------------------------------------------------

    def set_geometry(self, vertices: np.ndarray, normals: np.ndarray) -> None:
        """New vertex positions and unit normals, (V, 3) each (same topology)."""
        if len(vertices) != self.n_vertices or len(normals) != self.n_vertices:
            raise ValueError(f"set_geometry: expected {self.n_vertices} vertices, "
                             f"got {len(vertices)} and {len(normals)} normals")
        mi = self.mi
        self.params[f"{MESH}.vertex_positions"] = mi.Float(
            np.ascontiguousarray(vertices, np.float32).ravel())
        self.params[f"{MESH}.vertex_normals"] = mi.Float(
            np.ascontiguousarray(normals, np.float32).ravel())
        self.params.update()

    def set_normals(self, normals: np.ndarray) -> None:
        """New shading normals only, (V, 3); the positions (and the BVH) stay."""
        self.params[f"{MESH}.vertex_normals"] = self.mi.Float(
            np.ascontiguousarray(normals, np.float32).ravel())
        self.params.update()

    def set_albedo(self, albedo: np.ndarray) -> None:
        """New albedo texture, (T, T, 3) linear RGB (its size may change)."""
        self.params[self._albedo_key] = self.mi.TensorXf(np.ascontiguousarray(albedo, np.float32))
        self.params.update()

    def set_normal_map(self, encoded: np.ndarray) -> None:
        """New tangent-space normal map, (T, T, 3) encoded (n + 1) / 2 (needs normal_map=True)."""
        if self._normal_map_key is None:
            raise ValueError("set_normal_map: this scene was built without a normal map")
        self.params[self._normal_map_key] = self.mi.TensorXf(
            np.ascontiguousarray(encoded, np.float32))
        self.params.update()

    def set_pattern(self, pattern: np.ndarray) -> None:
        """New projected image, (H, W, 3) linear (needs a scene built with a pattern)."""
        if self._pattern_key is None:
            raise ValueError("set_pattern: this scene was built without a projector pattern")
        self.params[self._pattern_key] = self.mi.TensorXf(np.ascontiguousarray(pattern,
                                                                               np.float32))
        self.params.update()

    def set_light(self, position_mm, target_mm, up=None, intensity: float | None = None,
                  index: int = 0) -> None:
        """Move and aim projector ``index`` (its field of view is fixed when the scene is
        built)."""
        mi, old, key = self.mi, self.lights[index], _light_key(index)
        up = old.up if up is None else up
        self.params[f"{key}.to_world"] = _light_transform(mi, position_mm, target_mm, up)
        if intensity is not None:
            self.params[f"{key}.scale"] = mitsuba_scale(intensity)
        self.params.update()
        self.lights[index] = LightConfig(
            tuple(map(float, position_mm)), tuple(map(float, target_mm)), tuple(map(float, up)),
            old.fov_deg, old.intensity if intensity is None else float(intensity), old.pattern)

    # -- renders -----------------------------------------------------------------------------

    def render_rgb(self, view: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """Linear radiance (H, W, 3) float32 and coverage (H, W) float32 (fraction of the
        pixel's samples that hit the mesh) of camera ``view``; ``seed`` seeds the sampler."""
        img = self.mi.render(self.scene, sensor=self._sensor_index[view], spp=self.spp,
                             seed=int(seed))
        arr = np.array(img, dtype=np.float32)
        return np.ascontiguousarray(arr[..., :3]), np.ascontiguousarray(arr[..., 3])

    def render_lights(self, view: str, seed: int) -> tuple[list[np.ndarray], np.ndarray]:
        """Linear radiance (H, W, 3) float32 of camera ``view`` under each projector (with the
        ambient), rendered in one pass (multilight.py), and the coverage (H, W) float32."""
        if self._multilight is None:
            from .multilight import multilight_integrator
            emitters = {e.id(): e for e in self.scene.emitters()}
            self._multilight = multilight_integrator(
                [emitters[_light_key(k)] for k in range(len(self.lights))],
                self.scene.environment())
        img = np.array(self.mi.render(self.scene, sensor=self._sensor_index[view],
                                      integrator=self._multilight, spp=self.spp, seed=int(seed)),
                       dtype=np.float32)
        images = [img[..., :3]] + [img[..., 4 + 3 * k:7 + 3 * k]
                                   for k in range(len(self.lights) - 1)]
        return [np.ascontiguousarray(i) for i in images], np.ascontiguousarray(img[..., 3])

    def render_aov(self, view: str) -> dict[str, np.ndarray]:
        """Point samples at the pixel centres of camera ``view``: sh_normal (not renormalised),
        position, uv, albedo, each (H, W, C) float32 (zeros where the ray missed), as views into
        one array: the capture's renderer thread hands them on without copying them (its time is
        the capture's critical path; the writer thread's work on them makes new arrays)."""
        img = np.array(self.mi.render(self.scene, sensor=self._aov_sensors[view],
                                      integrator=self._aov, spp=1, seed=0), dtype=np.float32)
        out: dict[str, list] = {}
        for i, name in enumerate(self._aov_names):
            out.setdefault(name.split(".")[0], []).append(i)
        return {k: img[..., i[0]:i[-1] + 1] if i == list(range(i[0], i[-1] + 1)) else img[..., i]
                for k, i in out.items()}
