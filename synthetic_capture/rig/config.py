"""The rig's configuration: built-in presets, an optional TOML override, and validation.

A rig config describes what the thesis photographed (Ch. 5.1, Fig. 20): three calibrated cameras
(``left`` and ``right`` for the stereo of the markers, ``center`` for the normals), one projector
as the only light, an optional weak ambient term (the thesis's I_min), the skin's reflectance
model, the sensor and the render settings. Units: mm and degrees (docs/design.md §3).

``load_config(preset, path)`` starts from a preset (``tiny`` or ``default``), merges the TOML
file's tables over it field by field, and checks everything before anything renders. Every
problem raises :class:`facedetail.errors.InputError` naming the file and the field, e.g.
``rig.toml: light.position_mm: the light is behind the head (...)``.

TOML layout (every key optional; unknown keys are errors)::

    ambient = 0.02                  # radiance of a uniform environment (white surface -> +0.02)
    [head]      preset = "default"; identity = 0; seed = -1   (-1: the capture's --seed)
    [render]    spp = 8; sampler = "multijitter"
    [cameras.left]  position_mm = [x, y, z]; target_mm = [...]; up = [0, 1, 0]
                    fov_deg = 25.0; width = 1024; height = 1024      # likewise center, right
    [light]     position_mm, target_mm, up, fov_deg, intensity, pattern = "file.png" (optional)
                stereo_pattern = "none" | "speckle"  (an extra frame per view for dense stereo)
    [reflectance] model = "lambert" | "specular" | "soft"; roughness; specular;
                  scatter_mm; soft_weight
    [sensor]    exposure; full_well_e; photon_noise; read_noise_e; bits; curve = "srgb" | "linear"
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from facedetail.errors import InputError
from facedetail.geometry.cameras import Camera, look_at

VIEWS = ("left", "center", "right")
MODELS = ("lambert", "specular", "soft")
SAMPLERS = ("multijitter", "independent", "stratified")
CURVES = ("srgb", "linear")
STEREO_PATTERNS = ("none", "speckle")

# The subject as the head generator places it (see the head API): centred near the origin,
# looking along +Z, the face surface around z = +80..+100 mm. Validation of poses uses these.
HEAD_CENTRE_MM = np.array([0.0, 0.0, 0.0])
FACE_POINT_MM = np.array([0.0, 0.0, 90.0])
HEAD_RADIUS_MM = 110.0
FACE_AXIS = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class CameraConfig:
    position_mm: tuple[float, float, float]
    target_mm: tuple[float, float, float]
    up: tuple[float, float, float]
    fov_deg: float
    width: int
    height: int

    def camera(self) -> Camera:
        """The calibrated pinhole camera (OpenCV convention, principal point at the centre)."""
        return look_at(self.position_mm, self.target_mm, self.up, fov_x_deg=self.fov_deg,
                       width=self.width, height=self.height)


@dataclass(frozen=True)
class LightConfig:
    """The projector: at ``position_mm`` aiming at ``target_mm``; ``intensity`` is its on-axis
    radiant intensity I0, so a surface at distance d, tilted by θ_s from the light, θ_e off the
    axis, receives E = I0 · pattern · cos θ_s / (d² cos³ θ_e) (Mitsuba's scale = I0 / π).
    The pattern's row 0 is projected towards ``up`` and its column 0 to the projector's left as
    seen from behind it (the image appears unmirrored on a wall it faces). ``fov_deg`` is the
    full horizontal field; the vertical one follows the pattern's aspect (square without one)."""

    position_mm: tuple[float, float, float]
    target_mm: tuple[float, float, float]
    up: tuple[float, float, float]
    fov_deg: float
    intensity: float
    pattern: str | None = None  # absolute path of a PNG (sRGB) or EXR (linear) image, or None
    #: "speckle": every view records one more frame per expression with the projector showing
    #: a seeded random speckle (projector.speckle_pattern) instead of ``pattern``, for dense
    #: stereo; the truth records nothing new. "none" (the default): no such frame.
    stereo_pattern: str = "none"

    @property
    def direction(self) -> np.ndarray:
        """Unit vector along which the projector points, (3,)."""
        d = np.subtract(self.target_mm, self.position_mm, dtype=np.float64)
        return d / np.linalg.norm(d)


@dataclass(frozen=True)
class ReflectanceConfig:
    """Skin reflectance. ``lambert``: the thesis's assumption. ``specular``: Mitsuba's principled
    BSDF (Disney diffuse plus a GGX lobe of ``roughness`` and ``specular``). ``soft``: Lambertian
    shading on normals softened over ``scatter_mm`` (a stand-in for subsurface scattering; see
    rig/soft_normals.py), mixed with the true normals by ``soft_weight``."""

    model: str = "lambert"
    roughness: float = 0.35
    specular: float = 0.5
    scatter_mm: float = 1.5
    soft_weight: float = 0.8


@dataclass(frozen=True)
class SensorConfig:
    """The camera's sensor: linear value v = exposure · radiance, v = 1 is full well
    (``full_well_e`` electrons); Poisson photon noise (if ``photon_noise``), Gaussian read noise
    of ``read_noise_e`` electrons, clipping, the ``curve`` and quantisation to ``bits``."""

    exposure: float = 1.0
    full_well_e: float = 20000.0
    photon_noise: bool = True
    read_noise_e: float = 5.0
    bits: int = 8
    curve: str = "srgb"


@dataclass(frozen=True)
class RenderConfig:
    spp: int = 8
    sampler: str = "multijitter"


@dataclass(frozen=True)
class HeadConfig:
    preset: str = "default"  # key of synthetic_capture.head.PRESETS
    identity: int = 0        # index into that preset's identities (head seed = seed + offset)
    seed: int = -1           # the head's seed; -1: the capture's --seed (which also seeds noise)


@dataclass(frozen=True)
class RigConfig:
    cameras: dict  # view -> CameraConfig, in VIEWS order
    light: LightConfig
    ambient: float
    reflectance: ReflectanceConfig
    sensor: SensorConfig
    render: RenderConfig
    head: HeadConfig
    source: str = "preset default"  # where it came from, for messages

    def cameras_cv(self) -> dict[str, Camera]:
        return {v: self.cameras[v].camera() for v in VIEWS}

    def to_dict(self) -> dict:
        """Plain JSON-able dict (the resolved config, recorded in truth.json)."""
        d = asdict(self)
        d.pop("source")
        d["cameras"] = {v: asdict(self.cameras[v]) for v in VIEWS}
        return _listify(d)


def _listify(obj):
    if isinstance(obj, dict):
        return {k: _listify(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_listify(v) for v in obj]
    return obj


# --------------------------------------------------------------------------------------------
# Presets. Cameras about 600 mm from the face, left/right ±20° about the vertical axis through
# the face (left = world -X, the photographer's left), the projector above and beside the center
# camera. Intensity: E ≈ 0.8π on a surface facing the light, so white reads about 0.8.


def _ring(azimuth_deg: float, distance: float, target) -> list[float]:
    a = math.radians(azimuth_deg)
    t = np.asarray(target, np.float64)
    return (t + distance * np.array([math.sin(a), 0.0, math.cos(a)])).round(6).tolist()


def _preset(size: int, spp: int, head: str, fov_deg: float = 25.0) -> dict:
    target = [0.0, 0.0, 80.0]
    cam = {"target_mm": target, "up": [0.0, 1.0, 0.0], "fov_deg": fov_deg,
           "width": size, "height": size}
    return {
        "ambient": 0.02,
        "head": {"preset": head, "identity": 0, "seed": -1},
        "render": {"spp": spp, "sampler": "multijitter"},
        "cameras": {v: {**cam, "position_mm": _ring(az, 600.0, target)}
                    for v, az in zip(VIEWS, (-20.0, 0.0, 20.0))},
        "light": {"position_mm": [120.0, 180.0, 680.0], "target_mm": target,
                  "up": [0.0, 1.0, 0.0], "fov_deg": 30.0, "intensity": 1.0e6, "pattern": "",
                  "stereo_pattern": "none"},
        "reflectance": asdict(ReflectanceConfig()),
        "sensor": asdict(SensorConfig()),
    }


PRESETS = {
    # 8 spp: the one light is a delta projector and the multi-jittered samples split it and the
    # ambient evenly, so the render's own noise is only the pixel integral and the ambient's:
    # 0.0026 RMS at mean radiance 0.19 against a 256 spp reference (0.0018 at 16 spp, 0.0041 at
    # 4), under the sensor's shot noise (~0.003 there): 11 % more noise in the image than 16
    # spp, at half the render time (1.08 s vs 1.90 s a view on 2 cores)
    "default": _preset(1024, 8, "default"),
    # tests: 256 px with a tighter field of view, so the 3.5 mm markers span about 7 px
    # (at 112 px and 25 degrees they cover under 2 px and are never found)
    "tiny": _preset(256, 4, "tiny", fov_deg=18.0),
}


def preset_dict(name: str) -> dict:
    """A deep copy of a built-in preset as plain data (the TOML layout)."""
    if name not in PRESETS:
        raise InputError(None, "--preset", f"expected one of {', '.join(PRESETS)}, got {name!r}")
    return copy.deepcopy(PRESETS[name])


def load_config(preset: str = "default", path: str | Path | None = None,
                overrides: dict | None = None) -> RigConfig:
    """The validated rig config: ``preset``, then the TOML file at ``path``, then ``overrides``
    (same layout, for programs and tests) merged over it. Raises InputError naming the field."""
    data = preset_dict(preset)
    source = f"preset {preset}"
    base_dir = Path.cwd()
    if path is not None:
        path = Path(path)
        source = str(path)
        if not path.is_file():
            raise InputError(str(path), None, "rig config file not found")
        try:
            user = tomllib.loads(path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise InputError(str(path), None, f"not valid TOML ({exc})") from None
        _merge(data, user, "", source)
        base_dir = path.parent
    if overrides:
        _merge(data, copy.deepcopy(overrides), "", source)
    return _validate(data, source, base_dir)


def _merge(base: dict, user: dict, prefix: str, file: str) -> None:
    for key, value in user.items():
        field = f"{prefix}{key}"
        if key not in base:
            raise InputError(file, field, f"unknown field (expected one of "
                                          f"{', '.join(sorted(base))})")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise InputError(file, field, f"expected a table, got {value!r}")
            _merge(base[key], value, f"{field}.", file)
        else:
            base[key] = value


# --------------------------------------------------------------------------------------------
# Validation


class _Check:
    def __init__(self, file: str):
        self.file = file

    def fail(self, field: str, message: str):
        raise InputError(self.file, field, message)

    def number(self, v, field, *, lo=None, hi=None, lo_open=False, hi_open=False) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.fail(field, f"expected a finite number, got {v!r}")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            self.fail(field, f"expected a number {'>' if lo_open else '>='} {lo}, got {v!r}")
        if hi is not None and (v > hi or (hi_open and v == hi)):
            self.fail(field, f"expected a number {'<' if hi_open else '<='} {hi}, got {v!r}")
        return float(v)

    def integer(self, v, field, *, lo=None, hi=None) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(field, f"expected an integer, got {v!r}")
        if lo is not None and v < lo:
            self.fail(field, f"expected an integer >= {lo}, got {v}")
        if hi is not None and v > hi:
            self.fail(field, f"expected an integer <= {hi}, got {v}")
        return int(v)

    def vector(self, v, field) -> tuple[float, float, float]:
        if (not isinstance(v, (list, tuple)) or len(v) != 3 or
                not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                        and math.isfinite(x) for x in v)):
            self.fail(field, f"expected 3 finite numbers [x, y, z], got {v!r}")
        return tuple(float(x) for x in v)

    def choice(self, v, field, options):
        if isinstance(v, bool) or v not in options or type(v) is not type(options[0]):
            self.fail(field, f"expected one of {', '.join(map(str, options))}, got {v!r}")
        return v

    def boolean(self, v, field) -> bool:
        if not isinstance(v, bool):
            self.fail(field, f"expected true or false, got {v!r}")
        return v


def _fmt(p) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in p) + ")"


def _pose(c: _Check, d: dict, field: str):
    pos = c.vector(d["position_mm"], f"{field}.position_mm")
    tgt = c.vector(d["target_mm"], f"{field}.target_mm")
    up = c.vector(d["up"], f"{field}.up")
    fwd = np.subtract(tgt, pos)
    if np.linalg.norm(fwd) < 1e-6:
        c.fail(f"{field}.target_mm", f"expected a point other than position_mm {_fmt(pos)}")
    fwd = fwd / np.linalg.norm(fwd)
    if np.linalg.norm(up) < 1e-9 or np.linalg.norm(np.cross(fwd, up)) < 1e-6 * np.linalg.norm(up):
        c.fail(f"{field}.up", f"expected a vector not parallel to the viewing direction "
                              f"{_fmt(fwd)}, got {_fmt(up)}")
    fov = c.number(d["fov_deg"], f"{field}.fov_deg", lo=0, hi=180, lo_open=True, hi_open=True)
    if np.linalg.norm(np.subtract(pos, HEAD_CENTRE_MM)) < HEAD_RADIUS_MM:
        c.fail(f"{field}.position_mm", f"{_fmt(pos)} is inside the head (within "
                                       f"{HEAD_RADIUS_MM:g} mm of {_fmt(HEAD_CENTRE_MM)})")
    if np.dot(np.subtract(pos, FACE_POINT_MM), FACE_AXIS) <= 0:
        c.fail(f"{field}.position_mm", f"{_fmt(pos)} is behind the head: it must be in front "
                                       f"of the face (z > {FACE_POINT_MM[2]:g} mm; the head "
                                       "looks along +Z)")
    return pos, tgt, up, fov, fwd


def _camera(c: _Check, d: dict, view: str) -> CameraConfig:
    field = f"cameras.{view}"
    w = c.integer(d["width"], f"{field}.width", lo=1, hi=16384)
    h = c.integer(d["height"], f"{field}.height", lo=1, hi=16384)
    pos, tgt, up, fov, _ = _pose(c, d, field)
    cfg = CameraConfig(pos, tgt, up, fov, w, h)
    cam = cfg.camera()
    z = cam.depth(FACE_POINT_MM[None])[0]
    if z <= 0:
        c.fail(f"{field}.target_mm", f"the camera looks away from the head: the face "
                                     f"{_fmt(FACE_POINT_MM)} mm is behind it")
    px = cam.project(FACE_POINT_MM[None])[0]
    if not (-0.5 <= px[0] <= w - 0.5 and -0.5 <= px[1] <= h - 0.5):
        c.fail(f"{field}.target_mm", f"the camera looks away from the head: the face "
                                     f"{_fmt(FACE_POINT_MM)} mm projects to pixel {_fmt(px)}, "
                                     f"outside the {w}x{h} image")
    return cfg


def _light(c: _Check, d: dict, base_dir: Path) -> LightConfig:
    pos, tgt, up, fov, fwd = _pose(c, d, "light")
    to_face = FACE_POINT_MM - np.asarray(pos)
    angle = math.degrees(math.acos(np.clip(np.dot(fwd, to_face / np.linalg.norm(to_face)), -1, 1)))
    if angle > fov / 2:
        c.fail("light.target_mm", f"the projector does not light the face: the face "
                                  f"{_fmt(FACE_POINT_MM)} mm is {angle:.1f}° off its axis, "
                                  f"outside its {fov:g}° field of view")
    inten = c.number(d["intensity"], "light.intensity", lo=0, lo_open=True)
    pattern = d.get("pattern") or None
    if pattern is not None:
        if not isinstance(pattern, str):
            c.fail("light.pattern", f"expected a file name, got {pattern!r}")
        p = Path(pattern)
        p = p if p.is_absolute() else (base_dir / p)
        if not p.is_file():
            c.fail("light.pattern", f"file not found: {p}")
        if p.suffix.lower() not in (".png", ".exr"):
            c.fail("light.pattern", f"expected a .png (sRGB) or .exr (linear) image, got {p.name}")
        pattern = str(p.resolve())
    stereo = d.get("stereo_pattern", "none")
    if stereo not in STEREO_PATTERNS:
        c.fail("light.stereo_pattern", f"expected one of {', '.join(STEREO_PATTERNS)}, "
                                       f"got {stereo!r}")
    return LightConfig(pos, tgt, up, fov, inten, pattern, stereo)


def _validate(d: dict, source: str, base_dir: Path) -> RigConfig:
    c = _Check(source)
    cams = {v: _camera(c, d["cameras"][v], v) for v in VIEWS}
    light = _light(c, d["light"], base_dir)
    if light.pattern is not None:
        from .projector import load_pattern  # checks the image decodes, before rendering
        load_pattern(light.pattern, "light.pattern", source)
    ambient = c.number(d["ambient"], "ambient", lo=0)
    r = d["reflectance"]
    refl = ReflectanceConfig(
        model=c.choice(r["model"], "reflectance.model", MODELS),
        roughness=c.number(r["roughness"], "reflectance.roughness", lo=0, hi=1, lo_open=True),
        specular=c.number(r["specular"], "reflectance.specular", lo=0, hi=1),
        scatter_mm=c.number(r["scatter_mm"], "reflectance.scatter_mm", lo=0, lo_open=True),
        soft_weight=c.number(r["soft_weight"], "reflectance.soft_weight", lo=0, hi=1))
    s = d["sensor"]
    sensor = SensorConfig(
        exposure=c.number(s["exposure"], "sensor.exposure", lo=0, lo_open=True),
        full_well_e=c.number(s["full_well_e"], "sensor.full_well_e", lo=1),
        photon_noise=c.boolean(s["photon_noise"], "sensor.photon_noise"),
        read_noise_e=c.number(s["read_noise_e"], "sensor.read_noise_e", lo=0),
        bits=c.choice(s["bits"], "sensor.bits", (8, 16)),
        curve=c.choice(s["curve"], "sensor.curve", CURVES))
    rd = d["render"]
    render = RenderConfig(spp=c.integer(rd["spp"], "render.spp", lo=1, hi=4096),
                          sampler=c.choice(rd["sampler"], "render.sampler", SAMPLERS))
    hd = d["head"]
    if not isinstance(hd["preset"], str) or not hd["preset"]:
        c.fail("head.preset", f"expected a head preset name, got {hd['preset']!r}")
    head = HeadConfig(hd["preset"], c.integer(hd["identity"], "head.identity", lo=0),
                      c.integer(hd["seed"], "head.seed", lo=-1))
    return RigConfig(cams, light, ambient, refl, sensor, render, head, source)
