"""head.toml: parse and check a head package's description (no mesh or image is read here).

Every problem is one InputError naming head.toml and the field (a dotted TOML path), raised
before anything is read or written. The format is help.HEAD_TOML_HELP (also in the README).
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from facedetail.errors import InputError

from ..head.expressions import CONTROLS
from ..head.markers import MARKER_IDS
from .help import HEAD_TOML_HELP  # noqa: F401  (the format, for --help)

HEAD_TOML = "head.toml"
FORMAT_VERSION = 1
UNITS = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}
MESH_EXT = (".obj", ".ply")
ALBEDO_EXT = (".png", ".jpg", ".jpeg", ".exr")
DISPLACEMENT_EXT = (".exr",)
UV_LAYOUTS = ("own", "harness")
ALIGNS = ("landmarks", "transform", "none")
# the landmarks every package must name (standard marker ids): enough for a rigid alignment
# and for the thin-plate spline that places the harness's layers (all 26 are better)
REQUIRED_LANDMARKS = ("eye_outer_l", "eye_inner_l", "eye_inner_r", "eye_outer_r", "nose_tip",
                      "mouth_corner_l", "mouth_corner_r", "chin")
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_\-]*")     # usable as a folder name
_KEYS = {"format", "name", "units", "neutral", "uv_layout", "identity_seed", "texture_size",
         "align", "transform", "blendshapes", "expressions", "held_out", "drives", "landmarks",
         "markers", "albedo", "displacement", "identities"}




@dataclass(frozen=True)
class PackageSpec:
    """A checked head.toml. Paths are absolute. ``shapes``: every mesh that an expression's
    weights may name (the blendshapes, and each full-mesh expression under its own name);
    ``expressions`` / ``held_out``: name -> {shape: weight} (a full-mesh expression is
    {itself: 1.0}); a landmark or marker is an int (vertex of the neutral file) or (u, v)."""

    root: Path
    toml: Path
    name: str
    units: str
    neutral: Path
    uv_layout: str = "own"
    identity_seed: int | None = None
    texture_size: int | None = None
    align: str = "landmarks"
    rotation_deg: tuple = (0.0, 0.0, 0.0)
    translation_mm: tuple = (0.0, 0.0, 0.0)
    shapes: dict = field(default_factory=dict)          # name -> Path
    shape_fields: dict = field(default_factory=dict)    # name -> its field in head.toml
    expressions: dict = field(default_factory=dict)
    held_out: dict = field(default_factory=dict)
    drives: dict = field(default_factory=dict)          # shape -> {control: weight}
    landmarks: dict = field(default_factory=dict)
    markers: dict = field(default_factory=dict)
    albedo: Path | None = None
    displacement: dict = field(default_factory=dict)    # expression or shape -> Path
    identities: dict = field(default_factory=dict)      # name -> Path

    @property
    def scale(self) -> float:
        """mm per unit of the package's meshes."""
        return UNITS[self.units]

    def error(self, fld: str | None, message: str) -> InputError:
        return InputError(str(self.toml), fld, message)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class _Reader:
    def __init__(self, toml: Path, root: Path):
        self.toml, self.root = toml, root

    def err(self, fld, msg) -> InputError:
        return InputError(str(self.toml), fld, msg)

    def file(self, value, fld: str, exts: tuple) -> Path:
        if not isinstance(value, str) or not value:
            raise self.err(fld, f"expected a file name (string), got {value!r}")
        path = (self.root / value).resolve()
        if path.suffix.lower() not in exts:
            raise self.err(fld, f"{value!r}: expected one of {', '.join(exts)}")
        if not path.is_file():
            raise self.err(fld, f"file not found: {path}")
        return path

    def table(self, doc: dict, key: str, required: bool = False) -> dict:
        v = doc.get(key, {})
        if key not in doc and required:
            raise self.err(key, "required table is missing")
        if not isinstance(v, dict):
            raise self.err(key, f"expected a table, got {type(v).__name__}")
        return v

    def name(self, key: str, fld: str) -> str:
        if not _NAME.fullmatch(key):
            raise self.err(fld, "expected a name of letters, digits, '_' and '-' (it names a "
                                "folder of the dataset)")
        return key

    def point(self, value, fld: str):
        """A vertex index (int >= 0) or a UV position [u, v] in [0, 1]."""
        if isinstance(value, int) and not isinstance(value, bool):
            if value < 0:
                raise self.err(fld, f"expected a vertex index >= 0, got {value}")
            return int(value)
        if isinstance(value, list) and len(value) == 2 and all(_is_number(x) for x in value):
            if not all(0.0 <= x <= 1.0 for x in value):
                raise self.err(fld, f"UV position {value} outside [0, 1]")
            return (float(value[0]), float(value[1]))
        raise self.err(fld, f"expected a vertex index or a UV position [u, v], got {value!r}")


def read_spec(path) -> PackageSpec:
    """Parse and check ``path`` (a package folder or its head.toml); files must exist."""
    path = Path(path)
    toml = path / HEAD_TOML if path.is_dir() or path.suffix != ".toml" else path
    if not toml.is_file():
        raise InputError(str(toml), None, "file not found (a head package is a folder with a "
                                          f"{HEAD_TOML})")
    r = _Reader(toml.resolve(), toml.resolve().parent)
    try:
        doc = tomllib.loads(toml.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise r.err(None, f"not valid TOML ({exc})") from None
    unknown = sorted(set(doc) - _KEYS)
    if unknown:
        raise r.err(unknown[0], f"unknown key; expected some of {', '.join(sorted(_KEYS))}")
    if doc.get("format", FORMAT_VERSION) != FORMAT_VERSION:
        raise r.err("format", f"expected {FORMAT_VERSION}, got {doc['format']!r}")
    name = doc.get("name", r.root.name)
    if not isinstance(name, str):
        raise r.err("name", f"expected a string, got {name!r}")
    if "units" not in doc:
        raise r.err("units", f"required; one of {', '.join(UNITS)}")
    if doc["units"] not in UNITS:
        raise r.err("units", f"expected one of {', '.join(UNITS)}, got {doc['units']!r}")
    if "neutral" not in doc:
        raise r.err("neutral", "required: the neutral mesh (OBJ or PLY with UVs)")
    neutral = r.file(doc["neutral"], "neutral", MESH_EXT)
    kw: dict = {}
    for key, choices in (("uv_layout", UV_LAYOUTS), ("align", ALIGNS)):
        if key in doc and doc[key] not in choices:
            raise r.err(key, f"expected one of {', '.join(choices)}, got {doc[key]!r}")
    kw["uv_layout"] = doc.get("uv_layout", "own")
    for key, lo, hi in (("identity_seed", 0, 2 ** 31), ("texture_size", 16, 16384)):
        if key in doc:
            v = doc[key]
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise r.err(key, f"expected an integer in [{lo}, {hi}], got {v!r}")
            kw[key] = int(v)
    transform = r.table(doc, "transform")
    kw["align"] = doc.get("align", "transform" if transform else "landmarks")
    if transform and kw["align"] != "transform":
        raise r.err("transform", f"given with align = {kw['align']!r}; use align = "
                                 "\"transform\" (or drop the table)")
    for key in transform:
        if key not in ("rotation_deg", "translation_mm"):
            raise r.err(f"transform.{key}", "unknown key; expected rotation_deg or "
                                            "translation_mm")
        v = transform[key]
        if not (isinstance(v, list) and len(v) == 3 and all(_is_number(x) for x in v)):
            raise r.err(f"transform.{key}", f"expected three numbers, got {v!r}")
        kw[key] = tuple(float(x) for x in v)

    shapes, fields_ = {}, {}
    for key, value in r.table(doc, "blendshapes").items():
        fld = f"blendshapes.{key}"
        shapes[r.name(key, fld)] = r.file(value, fld, MESH_EXT)
        fields_[key] = fld
    expr_tables = {}
    for table in ("expressions", "held_out"):
        t = r.table(doc, table, required=(table == "expressions"))
        for key, value in t.items():
            fld = f"{table}.{key}"
            r.name(key, fld)
            if key == "neutral":
                raise r.err(fld, "'neutral' is the package's neutral mesh; give this "
                                 "expression another name")
            if key in expr_tables.get("expressions", {}):
                raise r.err(fld, f"the name {key!r} is already an expression")
            if isinstance(value, str):
                if key in shapes:       # a full mesh is a shape under its own name
                    raise r.err(fld, f"the name {key!r} is already a blendshape's")
                shapes[key] = r.file(value, fld, MESH_EXT)
                fields_[key] = fld
            elif not isinstance(value, dict):
                raise r.err(fld, f"expected a mesh file or a table of blendshape weights, got "
                                 f"{value!r}")
        expr_tables[table] = t
    if not expr_tables["expressions"]:
        raise r.err("expressions", "expected at least one expression besides the neutral")
    weights = {}
    for table, t in expr_tables.items():
        weights[table] = {}
        for key, value in t.items():
            if isinstance(value, str):
                weights[table][key] = {key: 1.0}
                continue
            w = {}
            for bs, x in value.items():
                fld = f"{table}.{key}.{bs}"
                if bs not in shapes:
                    raise r.err(fld, f"unknown blendshape; the package has "
                                     f"{', '.join(shapes) or 'none'}")
                if not _is_number(x):
                    raise r.err(fld, f"expected a number (the blendshape's weight), got {x!r}")
                w[bs] = float(x)
            weights[table][key] = w

    drives = {}
    for key, value in r.table(doc, "drives").items():
        fld = f"drives.{key}"
        if key not in shapes:
            raise r.err(fld, f"unknown blendshape or expression; the package has "
                             f"{', '.join(shapes)}")
        if not isinstance(value, dict):
            raise r.err(fld, f"expected a table of control = weight, got {value!r}")
        d = {}
        for c, x in value.items():
            if c not in CONTROLS:
                raise r.err(f"{fld}.{c}", f"unknown control; expected one of "
                                          f"{', '.join(CONTROLS)}")
            if not _is_number(x):
                raise r.err(f"{fld}.{c}", f"expected a number, got {x!r}")
            d[c] = float(x)
        drives[key] = d

    points = {}
    for table in ("landmarks", "markers"):
        points[table] = {}
        for key, value in r.table(doc, table, required=(table == "landmarks")).items():
            fld = f"{table}.{key}"
            if key not in MARKER_IDS:
                raise r.err(fld, f"not an id of the standard layout; expected some of "
                                 f"{', '.join(MARKER_IDS)}")
            points[table][key] = r.point(value, fld)
    missing = [k for k in REQUIRED_LANDMARKS if k not in points["landmarks"]]
    if missing:
        raise r.err("landmarks", f"missing {', '.join(missing)} (needed to align the head and "
                                 "place the harness's albedo, wrinkles and markers)")

    albedo = r.file(doc["albedo"], "albedo", ALBEDO_EXT) if "albedo" in doc else None
    displacement = {}
    for key, value in r.table(doc, "displacement").items():
        fld = f"displacement.{key}"
        if key not in shapes and key not in weights["expressions"] and \
                key not in weights["held_out"]:
            raise r.err(fld, "not an expression or blendshape of the package")
        displacement[key] = r.file(value, fld, DISPLACEMENT_EXT)
    identities = {}
    for key, value in r.table(doc, "identities").items():
        identities[key] = r.file(value, f"identities.{key}", MESH_EXT)
    if len(identities) == 1:
        raise r.err("identities", "expected two or more (the generic head is their mean), "
                                  "got one")
    return PackageSpec(root=r.root, toml=r.toml, name=name, units=doc["units"], neutral=neutral,
                       shapes=shapes, shape_fields=fields_, expressions=weights["expressions"],
                       held_out=weights["held_out"], drives=drives,
                       landmarks=points["landmarks"], markers=points["markers"], albedo=albedo,
                       displacement=displacement, identities=identities, **kw)
