"""Sweep parameters: ``--vary PATH=VALUES`` parsed, expanded into points, turned into rig overrides.

A *path* is either one of the study parameters below or any leaf of the rig config's TOML layout
(``render.spp``, ``cameras.left.fov_deg``, ``reflectance.roughness``, ...; see
synthetic_capture/rig/config.py). Study parameters (angles in degrees, lengths in mm):

  light.elevation_deg   the light's angle above the horizontal plane through its target
  light.azimuth_deg     its angle about the vertical axis through the target, from +Z towards +X
  light.distance_mm     its distance from the target
                        (each keeps the preset's other two coordinates: the preset's light is at
                        elevation 16.4°, azimuth 11.3°, distance 637.7 mm)
  cameras.baseline_deg  the angle of EACH side camera from the center camera about the vertical
                        axis through its target: left at −b, right at +b, so the full angle
                        between left and right is 2b. The preset (the thesis rig) is b = 20,
                        i.e. ±20°, 40° between the stereo pair. Distances and heights are kept.
  cameras.distance_mm   the distance of all three cameras from their targets (directions kept)
  skin.model            lambert | specular | subsurface  (-> reflectance.model lambert, specular,
                        soft: the softened-normal stand-in for subsurface scattering)
  sensor.read_noise     -> sensor.read_noise_e (electrons)
  sensor.exposure, ambient   as in the rig config

VALUES (parsed by the field's type: numbers, integers, true/false, words, ``[x,y,z]`` vectors):

  ``V1,V2,...``   a list of levels (commas inside ``[...]`` belong to a vector)
  ``A:B:N``       N evenly spaced levels from A to B inclusive (numeric fields; integers rounded)
  ``A:B``         the continuous interval [A, B]: only with ``--samples N``, which draws each
                  parameter uniformly (integers: each integer equally likely) from its interval,
                  or uniformly among its levels, with a seeded numpy Generator.

Without ``--samples`` the points are the full grid (the product of every parameter's levels, in
the order the --vary options were given). Every problem — an unknown path, a value of the wrong
type, an empty range, two parameters setting the same field, a point the rig refuses — raises
InputError naming the parameter (or the point) before anything runs.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
from dataclasses import dataclass

import numpy as np

from facedetail.errors import InputError
from synthetic_capture.rig.config import VIEWS, preset_dict

SKIN_MODELS = {"lambert": "lambert", "specular": "specular", "subsurface": "soft"}
NUMERIC = ("float", "int")


@dataclass(frozen=True)
class Study:
    """A study parameter: its value kind, allowed range or choices, the config leaves it sets,
    and the group whose members are combined into those leaves together."""

    kind: str                       # "float" | "int" | "str" | "bool" | "vector"
    touches: tuple[str, ...]
    group: str
    lo: float | None = None         # open bounds, for numbers
    hi: float | None = None
    choices: tuple[str, ...] = ()
    help: str = ""


_LIGHT = ("light.position_mm",)
_SIDES = ("cameras.left.position_mm", "cameras.right.position_mm")
_ALL_CAMS = tuple(f"cameras.{v}.position_mm" for v in VIEWS)

STUDIES: dict[str, Study] = {
    "light.elevation_deg": Study("float", _LIGHT, "light", -90.0, 90.0,
                                 help="light angle above the horizontal plane through its target"),
    "light.azimuth_deg": Study("float", _LIGHT, "light",
                               help="light angle about the vertical axis, from +Z towards +X"),
    "light.distance_mm": Study("float", _LIGHT, "light", 0.0, None,
                               help="light distance from its target"),
    "cameras.baseline_deg": Study("float", _SIDES, "cameras", 0.0, 90.0,
                                  help="each side camera's angle from the center camera "
                                       "(full stereo angle = 2x)"),
    "cameras.distance_mm": Study("float", _ALL_CAMS, "cameras", 0.0, None,
                                 help="distance of every camera from its target"),
    "skin.model": Study("str", ("reflectance.model",), "skin.model",
                        choices=tuple(SKIN_MODELS), help="skin reflectance model"),
    "sensor.read_noise": Study("float", ("sensor.read_noise_e",), "sensor.read_noise",
                               help="read noise in electrons (sensor.read_noise_e)"),
}


@dataclass(frozen=True)
class Axis:
    """One varied parameter: ``levels`` (discrete values) or ``interval`` (A:B, --samples only).

    ``kind`` is the value type; ``touches`` the rig-config leaves it sets."""

    path: str
    spec: str
    kind: str
    touches: tuple[str, ...]
    group: str
    levels: tuple = ()
    interval: tuple[float, float] | None = None

    @property
    def numeric(self) -> bool:
        return self.kind in NUMERIC


# --------------------------------------------------------------------------------------------
# Paths and values


def _leaf(data: dict, path: str):
    node = data
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None, False
        node = node[part]
    return node, True


def _kind_of(value) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, (list, tuple)):
        return "vector"
    return "str"


def resolve_path(path: str, preset: str) -> Study:
    """The Study of ``path``: a study parameter, or a raw rig-config leaf (typed by the preset's
    value). Raises InputError for anything else."""
    if path in STUDIES:
        return STUDIES[path]
    field = f"--vary {path}"
    value, found = _leaf(preset_dict(preset), path)
    if not found:
        raise InputError(None, field, "unknown parameter path; expected one of "
                         f"{', '.join(STUDIES)}, or a field of the rig config such as "
                         "render.spp, cameras.left.fov_deg, reflectance.roughness, "
                         "sensor.full_well_e")
    if isinstance(value, dict):
        raise InputError(None, field, f"is a table, not a value; expected one of its fields: "
                         f"{', '.join(f'{path}.{k}' for k in value)}")
    return Study(_kind_of(value), (path,), path)


def parse_value(text: str, study: Study, field: str):
    """One value of ``study``'s kind from ``text``."""
    text = text.strip()
    if not text:
        raise InputError(None, field, "empty value")
    kind = study.kind
    if kind == "bool":
        if text.lower() not in ("true", "false"):
            raise InputError(None, field, f"expected true or false, got {text!r}")
        return text.lower() == "true"
    if kind == "int":
        try:
            return int(text)
        except ValueError:
            raise InputError(None, field, f"expected an integer, got {text!r}") from None
    if kind == "float":
        try:
            v = float(text)
        except ValueError:
            raise InputError(None, field, f"expected a number, got {text!r}") from None
        return _check_number(v, study, field)
    if kind == "vector":
        try:
            v = json.loads(text)
        except json.JSONDecodeError:
            v = None
        if (not isinstance(v, list) or len(v) != 3 or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                for x in v)):
            raise InputError(None, field, f"expected 3 numbers [x,y,z], got {text!r}")
        return [float(x) for x in v]
    if study.choices and text not in study.choices:
        raise InputError(None, field, f"expected one of {', '.join(study.choices)}, got {text!r}")
    return text


def _check_number(v: float, study: Study, field: str) -> float:
    if not math.isfinite(v):
        raise InputError(None, field, f"expected a finite number, got {v!r}")
    if study.lo is not None and v <= study.lo or study.hi is not None and v >= study.hi:
        lo = "-inf" if study.lo is None else f"{study.lo:g}"
        hi = "inf" if study.hi is None else f"{study.hi:g}"
        raise InputError(None, field, f"expected a number in the open interval ({lo}, {hi}), "
                                      f"got {v:g}")
    return v


def _split_top(text: str) -> list[str]:
    """Split at commas outside square brackets."""
    parts, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch == "[") - (ch == "]")
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    return parts


def parse_vary(spec: str, preset: str) -> Axis:
    """One ``--vary PATH=VALUES`` option (see the module docstring) -> Axis."""
    if "=" not in spec:
        raise InputError(None, "--vary", f"expected PATH=V1,V2,... or PATH=A:B:N, got {spec!r}")
    path, values = (s.strip() for s in spec.split("=", 1))
    if not path:
        raise InputError(None, "--vary", f"missing parameter path before '=' in {spec!r}")
    study = resolve_path(path, preset)
    field = f"--vary {path}"
    if not values:
        raise InputError(None, field, "no values given; expected V1,V2,... or A:B:N")
    base = {"path": path, "spec": spec, "kind": study.kind, "touches": study.touches,
            "group": study.group}
    if study.kind in NUMERIC and ":" in values:
        return Axis(**base, **_parse_range(values, study, field))
    parts = _split_top(values)
    levels = []
    for i, p in enumerate(parts):
        if not p.strip():
            raise InputError(None, field, f"empty value at position {i + 1} of {values!r}")
        levels.append(parse_value(p, study, field))
    for i, v in enumerate(levels):
        if v in levels[:i]:
            raise InputError(None, field, f"value {parts[i].strip()!r} is given twice")
    return Axis(**base, levels=tuple(levels))


def _parse_range(values: str, study: Study, field: str) -> dict:
    parts = values.split(":")
    if len(parts) not in (2, 3):
        raise InputError(None, field, f"expected a range A:B:N (or A:B with --samples), "
                                      f"got {values!r}")
    num = Study("float", study.touches, study.group, study.lo, study.hi)
    a, b = (parse_value(p, num, field) for p in parts[:2])
    if a > b:
        raise InputError(None, field, f"empty range {values!r}: the start {a:g} is above the "
                                      f"end {b:g}")
    if study.kind == "int" and (a != int(a) or b != int(b)):
        raise InputError(None, field, f"expected integer bounds, got {values!r}")
    if len(parts) == 2:
        return {"interval": (a, b)}
    try:
        n = int(parts[2])
    except ValueError:
        raise InputError(None, field, f"expected an integer number of levels N in A:B:N, "
                                      f"got {parts[2]!r}") from None
    if n < 1:
        raise InputError(None, field, f"empty range {values!r}: N must be at least 1")
    if n == 1 and a != b or n > 1 and a == b:
        raise InputError(None, field, f"range {values!r}: N = 1 needs A = B, and A = B needs "
                                      "N = 1")
    levels = np.linspace(a, b, n)
    if study.kind == "int":
        levels = np.round(levels).astype(int)
        if len(set(levels.tolist())) != n:
            raise InputError(None, field, f"range {values!r} repeats integers: at most "
                                          f"{int(b - a) + 1} levels fit")
        return {"levels": tuple(int(v) for v in levels)}
    return {"levels": tuple(float(f"{v:.10g}") for v in levels)}


def check_axes(axes: list[Axis], samples: int | None) -> None:
    """Cross-checks: at least one axis, each path once, no two setting the same config field,
    intervals only with --samples."""
    if not axes:
        raise InputError(None, "--vary", "nothing to vary: give at least one --vary PATH=VALUES")
    if samples is not None and (isinstance(samples, bool) or not isinstance(samples, int)
                                or samples < 1):
        raise InputError(None, "--samples", f"expected an integer >= 1, got {samples!r}")
    seen: dict[str, Axis] = {}
    for ax in axes:
        if ax.path in {a.path for a in seen.values()}:
            raise InputError(None, f"--vary {ax.path}", "given twice; list all its values in "
                                                        "one --vary")
        for leaf in ax.touches:
            other = seen.get(leaf)
            if other is not None and other.group != ax.group:
                raise InputError(None, f"--vary {ax.path}", f"sets {leaf}, which --vary "
                                 f"{other.path} sets too; vary only one of them")
            seen[leaf] = ax
        if ax.interval is not None and samples is None:
            a, b = ax.interval
            raise InputError(None, f"--vary {ax.path}", f"the interval {a:g}:{b:g} needs "
                             "--samples N; for a grid give A:B:N (N levels)")


# --------------------------------------------------------------------------------------------
# Points


def grid_points(axes: list[Axis]) -> list[dict]:
    """The full grid: every combination of the axes' levels, first axis slowest."""
    return [dict(zip((a.path for a in axes), combo))
            for combo in itertools.product(*(a.levels for a in axes))]


def sample_points(axes: list[Axis], n: int, rng: np.random.Generator) -> list[dict]:
    """``n`` random points (intervals uniform, levels uniform); repeated points are dropped."""
    points: list[dict] = []
    for _ in range(n):
        p = {}
        for ax in axes:
            if ax.interval is not None:
                a, b = ax.interval
                p[ax.path] = (int(rng.integers(int(a), int(b) + 1)) if ax.kind == "int"
                              else float(f"{rng.uniform(a, b):.6g}"))
            else:
                p[ax.path] = ax.levels[int(rng.integers(len(ax.levels)))]
        if p not in points:
            points.append(p)
    return points


def describe(point: dict) -> str:
    """``light.elevation_deg=10, cameras.baseline_deg=20``."""
    return ", ".join(f"{k}={json.dumps(v) if isinstance(v, list) else v}"
                     for k, v in point.items())


# --------------------------------------------------------------------------------------------
# Point -> rig-config overrides


def spherical(offset) -> tuple[float, float, float]:
    """(elevation_deg, azimuth_deg, distance_mm) of a position relative to its target: elevation
    above the horizontal (XZ) plane, azimuth about +Y from +Z towards +X."""
    x, y, z = (float(c) for c in offset)
    d = math.sqrt(x * x + y * y + z * z)
    return math.degrees(math.asin(y / d)), math.degrees(math.atan2(x, z)), d


def from_spherical(elevation_deg: float, azimuth_deg: float, distance_mm: float) -> np.ndarray:
    """Inverse of ``spherical``: the offset (3,) from the target."""
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    return distance_mm * np.array([math.cos(e) * math.sin(a), math.sin(e),
                                   math.cos(e) * math.cos(a)])


def _set(tree: dict, path: str, value) -> None:
    *head, last = path.split(".")
    for part in head:
        tree = tree.setdefault(part, {})
    tree[last] = value


def _coords(data: dict, base: dict, node: str) -> tuple[np.ndarray, list[float]]:
    """(target in ``data``, spherical coordinates of the position in ``base``) of a posed
    node ("light", "cameras.left", ...)."""
    b, _ = _leaf(base, node)
    d, _ = _leaf(data, node)
    return (np.asarray(d["target_mm"], np.float64),
            list(spherical(np.subtract(b["position_mm"], b["target_mm"]))))


def _position(target: np.ndarray, coords: list[float]) -> list[float]:
    return (target + from_spherical(*coords)).round(6).tolist()


def point_overrides(point: dict, preset: str) -> dict:
    """The rig-config overrides (TOML layout) of one point. Raw paths are set as given; the
    study parameters move positions about their (possibly overridden) targets, starting from
    the preset's spherical coordinates."""
    base = preset_dict(preset)
    data = copy.deepcopy(base)
    out: dict = {}
    for path, v in point.items():
        if path not in STUDIES:
            _set(out, path, v)
            _set(data, path, v)
    if "skin.model" in point:
        _set(out, "reflectance.model", SKIN_MODELS[point["skin.model"]])
    if "sensor.read_noise" in point:
        _set(out, "sensor.read_noise_e", float(point["sensor.read_noise"]))
    light = [point.get(k) for k in ("light.elevation_deg", "light.azimuth_deg",
                                    "light.distance_mm")]
    if any(v is not None for v in light):
        target, coords = _coords(data, base, "light")
        coords = [float(v) if v is not None else c for v, c in zip(light, coords)]
        _set(out, "light.position_mm", _position(target, coords))
    baseline, dist = point.get("cameras.baseline_deg"), point.get("cameras.distance_mm")
    if baseline is not None or dist is not None:
        _, centre = _coords(data, base, "cameras.center")
        for view, side in zip(VIEWS, (-1, 0, 1)):
            if side and baseline is None and dist is None or not side and dist is None:
                continue
            target, coords = _coords(data, base, f"cameras.{view}")
            if baseline is not None and side:
                coords[1] = centre[1] + side * float(baseline)
            if dist is not None:
                coords[2] = float(dist)
            _set(out, f"cameras.{view}.position_mm", _position(target, coords))
    return out


__all__ = ["Axis", "Study", "STUDIES", "SKIN_MODELS", "parse_vary", "check_axes", "grid_points",
           "sample_points", "point_overrides", "describe", "spherical", "from_spherical",
           "resolve_path", "parse_value"]
