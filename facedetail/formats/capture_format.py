"""The capture format (docs/design.md §4): typed objects, a writer and a checking reader.

A capture is what a real rig hands over: ``capture.json``, ``generic_head.ply`` and
``frames/<expression>/{left,center,right}.{exr,png}``. The reader here opens only those; it has no
way to reach the ground truth folder that a synthetic dataset keeps beside them.

A dataset counts as complete only once :func:`mark_complete` has written ``COMPLETE`` last; the
reader refuses a folder without it, so a crash midway never looks like a whole dataset.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from facedetail.errors import InputError
from facedetail.formats.atomic import write_json
from facedetail.formats.exr import exr_size, read_exr
from facedetail.formats.images import png_size, read_png, srgb_to_linear
from facedetail.geometry.cameras import Camera

SCHEMA_VERSION = 1
CAPTURE_FILE = "capture.json"
COMPLETE_FILE = "COMPLETE"
VIEWS = ("left", "center", "right")
LIGHT_TYPES = ("projector", "point", "directional")
FRAME_KINDS = ("exr", "png")
#: The optional stereo frame of a view (``light.stereo_pattern = "speckle"`` in the rig): an
#: 8-bit sRGB PNG like ``png``, taken with the projector showing a random speckle. Only dense
#: stereo reads it; the shading solve never does.
STEREO_KIND = "speckle"
ALL_FRAME_KINDS = FRAME_KINDS + (STEREO_KIND,)
#: Region codes of the generic head's template label map (``extra.generic_head_labels``, an 8-bit
#: PNG in UV space): the regions the thesis skips are annotated on the template, not on the subject.
REGION_CODES = {"background": 0, "skin": 1, "brow": 2, "lip": 3, "eye": 4, "marker": 5, "blemish": 6}


@dataclass(frozen=True)
class Light:
    """The rig's one light. position_mm (3,), direction (3,) unit (where it points), fov_deg,
    intensity (radiant intensity scale, > 0). ``type`` is one of LIGHT_TYPES."""

    type: str
    position_mm: np.ndarray
    direction: np.ndarray
    fov_deg: float
    intensity: float

    def direction_to_light(self, points_mm: np.ndarray) -> np.ndarray:
        """Unit vectors from surface points (N, 3) towards the light, (N, 3)."""
        if self.type == "directional":
            return np.broadcast_to(-self.direction, np.shape(points_mm)).copy()
        d = self.position_mm - np.asarray(points_mm, np.float64)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)


@dataclass(frozen=True)
class MarkerLayout:
    """Painted markers: ids (M,) str, vertex indices on the generic head (M,) int,
    colour as linear RGB (3,), diameter in mm."""

    ids: tuple[str, ...]
    vertex_indices: np.ndarray
    colour_linear: np.ndarray
    diameter_mm: float


@dataclass
class Capture:
    """Everything a method may know about a capture. ``root`` is the dataset folder."""

    root: Path
    cameras: dict[str, Camera]
    light: Light
    ambient: float
    expressions: list[str]
    neutral: str
    markers: MarkerLayout
    frames: dict[str, dict[str, dict[str, str]]]
    generic_head: str = "generic_head.ply"
    extra: dict = field(default_factory=dict)
    #: Expressions rendered for scoring only (``extra.held_out``): their frames can be read
    #: (``frames`` holds them too) but they are not prototypes.
    held_out: list[str] = field(default_factory=list)

    @property
    def all_expressions(self) -> list[str]:
        """The prototypes (``expressions``) followed by the held-out expressions."""
        return list(self.expressions) + list(self.held_out)

    def frame_path(self, expression: str, view: str, kind: str = "png") -> Path:
        return self.root / self.frames[expression][view][kind]

    def has_kind(self, kind: str) -> bool:
        """Whether every view of every expression has a frame of ``kind``."""
        return all(kind in self.frames[e][v] for e in self.all_expressions for v in VIEWS)

    def load_image(self, expression: str, view: str, kind: str = "png") -> np.ndarray:
        """The frame as linear RGB, (H, W, 3) float32: PNGs are decoded through the sRGB curve
        and scaled to [0, 1]; EXRs are linear already. Checks the size against the camera."""
        path = self.frame_path(expression, view, kind)
        cam = self.cameras[view]
        if kind != "exr":                       # png, and the stereo frame (a PNG too)
            raw = read_png(path)
            if raw.ndim != 3 or raw.shape[2] != 3:
                raise InputError(str(path), None, f"expected an RGB image, got shape {raw.shape}")
            img = srgb_to_linear(raw.astype(np.float32) / float(np.iinfo(raw.dtype).max))
        else:
            layers = read_exr(path)
            if "RGB" not in layers:
                raise InputError(str(path), None, f"expected an RGB layer, got {sorted(layers)}")
            img = layers["RGB"][..., :3]
        if img.shape[:2] != (cam.height, cam.width):
            raise InputError(str(path), None, f"expected {cam.width}x{cam.height} pixels, "
                             f"got {img.shape[1]}x{img.shape[0]}")
        return img

    def to_json(self) -> dict:
        cams = {v: {"K": c.K.tolist(), "R_w2c": c.R_w2c.tolist(), "t_w2c_mm": c.t_w2c_mm.tolist(),
                    "width": c.width, "height": c.height} for v, c in self.cameras.items()}
        lt = self.light
        return {
            "schema_version": SCHEMA_VERSION,
            "units": "mm",
            "generic_head": self.generic_head,
            "cameras": cams,
            "light": {"type": lt.type, "position_mm": np.asarray(lt.position_mm).tolist(),
                      "direction": np.asarray(lt.direction).tolist(), "fov_deg": lt.fov_deg,
                      "intensity": lt.intensity},
            "ambient": self.ambient,
            "expressions": list(self.expressions),
            "neutral": self.neutral,
            "markers": {"ids": list(self.markers.ids),
                        "vertex_indices": np.asarray(self.markers.vertex_indices).tolist(),
                        "colour_linear": np.asarray(self.markers.colour_linear).tolist(),
                        "diameter_mm": self.markers.diameter_mm},
            "frames": {e: self.frames[e] for e in self.expressions},
            **({"extra": self.extra} if self.extra else {}),
        }


def frame_path(expression: str, view: str, kind: str) -> str:
    """A frame's standard relative path: frames/<expression>/<view>.<kind>, and
    frames/<expression>/<view>_speckle.png for the stereo frame."""
    if kind == STEREO_KIND:
        return f"frames/{expression}/{view}_{STEREO_KIND}.png"
    return f"frames/{expression}/{view}.{kind}"


def frame_files(expressions, kinds=FRAME_KINDS) -> dict[str, dict[str, dict[str, str]]]:
    """The standard relative frame paths of ``kinds`` (frame_path) of every view."""
    return {e: {v: {k: frame_path(e, v, k) for k in kinds} for v in VIEWS} for e in expressions}


def write_capture(capture: Capture) -> None:
    """Write ``capture.json`` atomically (frames and head are written by the producer)."""
    write_json(Path(capture.root) / CAPTURE_FILE, capture.to_json())


def mark_complete(root: str | os.PathLike) -> None:
    """Declare the dataset whole. Call last, after every file it names has been written."""
    write_json(Path(root) / COMPLETE_FILE, {"complete": True, "schema_version": SCHEMA_VERSION})


def is_complete(root: str | os.PathLike) -> bool:
    return (Path(root) / COMPLETE_FILE).is_file()


# --------------------------------------------------------------------------------------------
# Reading, with one clear error per problem: "<file>: <json.path>: expected ..., got ...".


class _Reader:
    """Typed access to a parsed JSON document that reports the file and the JSON path."""

    def __init__(self, file: str):
        self.file = file

    def fail(self, path: str, message: str):
        raise InputError(self.file, path, message)

    def get(self, obj: dict, key: str, path: str):
        if not isinstance(obj, dict):
            self.fail(path, f"expected an object, got {type(obj).__name__}")
        if key not in obj:
            self.fail(f"{path}.{key}" if path else key, "required field is missing")
        return obj[key]

    def number(self, value, path: str, *, positive=False, nonneg=False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(path, f"expected a finite number, got {value!r}")
        if positive and value <= 0:
            self.fail(path, f"expected a number > 0, got {value!r}")
        if nonneg and value < 0:
            self.fail(path, f"expected a number >= 0, got {value!r}")
        return float(value)

    def integer(self, value, path: str, *, positive=False) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(path, f"expected an integer, got {value!r}")
        if positive and value <= 0:
            self.fail(path, f"expected an integer > 0, got {value!r}")
        return int(value)

    def string(self, value, path: str) -> str:
        if not isinstance(value, str) or not value:
            self.fail(path, f"expected a non-empty string, got {value!r}")
        return value

    def matrix(self, value, path: str, shape: tuple[int, ...]) -> np.ndarray:
        want = "x".join(map(str, shape))
        try:
            arr = np.array(value, dtype=object)
        except Exception:
            arr = None
        if arr is None or arr.shape != shape:
            got = "x".join(map(str, arr.shape)) if arr is not None and arr.ndim else repr(value)
            self.fail(path, f"expected {want} numbers, got {got}")
        flat = arr.ravel()
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                   for x in flat):
            self.fail(path, f"expected {want} finite numbers, got a non-number entry")
        return arr.astype(np.float64)


def _read_camera(r: _Reader, obj, path: str) -> Camera:
    K = r.matrix(r.get(obj, "K", path), f"{path}.K", (3, 3))
    if abs(K[2, 0]) + abs(K[2, 1]) > 0 or K[2, 2] != 1 or K[0, 0] <= 0 or K[1, 1] <= 0:
        r.fail(f"{path}.K", "expected an intrinsic matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] "
                            "with fx, fy > 0")
    R = r.matrix(r.get(obj, "R_w2c", path), f"{path}.R_w2c", (3, 3))
    err = np.abs(R @ R.T - np.eye(3)).max()
    if err > 1e-6 or np.linalg.det(R) < 0:
        r.fail(f"{path}.R_w2c", f"expected a rotation matrix (RRᵀ = I, det = +1), got "
                                f"|RRᵀ - I| = {err:.3g}, det = {np.linalg.det(R):.3g}")
    t = r.matrix(r.get(obj, "t_w2c_mm", path), f"{path}.t_w2c_mm", (3,))
    w = r.integer(r.get(obj, "width", path), f"{path}.width", positive=True)
    h = r.integer(r.get(obj, "height", path), f"{path}.height", positive=True)
    return Camera(K, R, t, w, h)


def _read_light(r: _Reader, obj) -> Light:
    kind = r.string(r.get(obj, "type", "light"), "light.type")
    if kind not in LIGHT_TYPES:
        r.fail("light.type", f"expected one of {', '.join(LIGHT_TYPES)}, got {kind!r}")
    pos = r.matrix(r.get(obj, "position_mm", "light"), "light.position_mm", (3,))
    d = r.matrix(r.get(obj, "direction", "light"), "light.direction", (3,))
    n = np.linalg.norm(d)
    if n < 1e-9:
        r.fail("light.direction", "expected a non-zero direction vector, got length 0")
    fov = r.number(r.get(obj, "fov_deg", "light"), "light.fov_deg", positive=True)
    if fov >= 180:
        r.fail("light.fov_deg", f"expected a field of view below 180 degrees, got {fov}")
    inten = r.number(r.get(obj, "intensity", "light"), "light.intensity", positive=True)
    return Light(kind, pos, d / n, fov, inten)


def read_capture(root: str | os.PathLike, *, check_files: bool = True) -> Capture:
    """Read and check ``root/capture.json``; return the Capture.

    Checks schema_version, units, every required field and its type and shape, that each R is a
    rotation, that the dataset is complete, and (``check_files``) that every named file exists
    and has its camera's image size. Raises InputError on the first problem.
    """
    root = Path(root)
    file = str(root / CAPTURE_FILE)
    if not root.is_dir():
        raise InputError(str(root), None, "dataset folder not found")
    if not (root / CAPTURE_FILE).is_file():
        raise InputError(file, None, "file not found (expected the capture description)")
    try:
        doc = json.loads((root / CAPTURE_FILE).read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(file, None, f"not valid JSON ({exc})") from None
    r = _Reader(file)
    if not isinstance(doc, dict):
        r.fail("", f"expected a JSON object at the top level, got {type(doc).__name__}")
    version = r.get(doc, "schema_version", "")
    if version != SCHEMA_VERSION:
        r.fail("schema_version", f"expected {SCHEMA_VERSION}, got {version!r}")
    units = r.get(doc, "units", "")
    if units != "mm":
        r.fail("units", f"expected \"mm\", got {units!r}")
    if not is_complete(root):
        raise InputError(str(root), None, f"incomplete dataset: {COMPLETE_FILE} is missing "
                         "(the writer did not finish; rerun it, with --resume if it has one)")

    cams_obj = r.get(doc, "cameras", "")
    if not isinstance(cams_obj, dict):
        r.fail("cameras", "expected an object with left, center and right")
    cameras = {}
    for v in VIEWS:
        cameras[v] = _read_camera(r, r.get(cams_obj, v, "cameras"), f"cameras.{v}")
    light = _read_light(r, r.get(doc, "light", ""))
    ambient = r.number(r.get(doc, "ambient", ""), "ambient", nonneg=True)

    exprs = r.get(doc, "expressions", "")
    if not isinstance(exprs, list) or not exprs:
        r.fail("expressions", f"expected a non-empty list of names, got {exprs!r}")
    for i, e in enumerate(exprs):
        r.string(e, f"expressions[{i}]")
    if len(set(exprs)) != len(exprs):
        dup = sorted({e for e in exprs if exprs.count(e) > 1})
        r.fail("expressions", f"expected unique names, got duplicates {dup}")
    neutral = r.string(r.get(doc, "neutral", ""), "neutral")
    if neutral not in exprs:
        r.fail("neutral", f"expected one of the expressions, got {neutral!r}")

    mk = r.get(doc, "markers", "")
    ids = r.get(mk, "ids", "markers")
    vidx = r.get(mk, "vertex_indices", "markers")
    if not isinstance(ids, list) or not all(isinstance(i, str) and i for i in ids):
        r.fail("markers.ids", "expected a list of non-empty strings")
    if len(set(ids)) != len(ids):
        r.fail("markers.ids", "expected unique marker ids")
    if not isinstance(vidx, list) or len(vidx) != len(ids):
        r.fail("markers.vertex_indices", f"expected {len(ids)} vertex indices (one per id), "
                                         f"got {len(vidx) if isinstance(vidx, list) else vidx!r}")
    for i, x in enumerate(vidx):
        if r.integer(x, f"markers.vertex_indices[{i}]") < 0:
            r.fail(f"markers.vertex_indices[{i}]", f"expected an index >= 0, got {x}")
    if len(ids) < 4:
        r.fail("markers.ids", f"expected at least 4 markers, got {len(ids)}")
    colour = r.matrix(r.get(mk, "colour_linear", "markers"), "markers.colour_linear", (3,))
    diameter = r.number(r.get(mk, "diameter_mm", "markers"), "markers.diameter_mm", positive=True)
    markers = MarkerLayout(tuple(ids), np.asarray(vidx, np.int64), colour, diameter)

    head = r.string(r.get(doc, "generic_head", ""), "generic_head")
    frames = _read_frames(r, r.get(doc, "frames", ""), exprs, "frames")
    extra = doc.get("extra", {})
    if not isinstance(extra, dict):
        r.fail("extra", f"expected an object, got {type(extra).__name__}")
    held = []
    if "held_out" in extra:
        ho = extra["held_out"]
        held = r.get(ho, "expressions", "extra.held_out")
        if not isinstance(held, list) or not all(isinstance(e, str) and e for e in held):
            r.fail("extra.held_out.expressions", "expected a list of names")
        clash = sorted(set(held) & set(exprs))
        if clash or len(set(held)) != len(held):
            r.fail("extra.held_out.expressions", f"expected names unique and apart from the "
                                                 f"prototypes, got {clash or held}")
        frames.update(_read_frames(r, r.get(ho, "frames", "extra.held_out"), held,
                                   "extra.held_out.frames"))
    labels = extra.get("generic_head_labels")
    if labels is not None:
        r.string(labels, "extra.generic_head_labels")
        if Path(labels).is_absolute() or ".." in Path(labels).parts:
            r.fail("extra.generic_head_labels", f"expected a path inside the dataset, got "
                                                f"{labels!r}")
    cap = Capture(root, cameras, light, ambient, list(exprs), neutral, markers, frames, head,
                  extra, list(held))
    if check_files:
        _check_files(r, cap)
    return cap


def _read_frames(r: _Reader, frames, exprs: list[str], path: str) -> dict:
    """The frame table of ``exprs``: expression -> view -> kind -> relative path."""
    if not isinstance(frames, dict):
        r.fail(path, "expected an object mapping expressions to views")
    out = {}
    for e in exprs:
        fe = r.get(frames, e, path)
        for v in VIEWS:
            fv = r.get(fe, v, f"{path}.{e}")
            if not isinstance(fv, dict) or not fv or not set(fv) <= set(ALL_FRAME_KINDS):
                r.fail(f"{path}.{e}.{v}", f"expected an object with keys among "
                                          f"{ALL_FRAME_KINDS}")
            for k, rel in fv.items():
                r.string(rel, f"{path}.{e}.{v}.{k}")
                if Path(rel).is_absolute() or ".." in Path(rel).parts:
                    r.fail(f"{path}.{e}.{v}.{k}", f"expected a path inside the dataset, got {rel!r}")
        out[e] = fe
    return out


def _check_files(r: _Reader, cap: Capture) -> None:
    from facedetail.formats.mesh_io import read_ply  # local: only the file check needs the mesh

    head_path = cap.root / cap.generic_head
    if not head_path.is_file():
        r.fail("generic_head", f"file not found: {head_path}")
    n_vertices = len(read_ply(head_path).vertices)
    bad = cap.markers.vertex_indices >= n_vertices
    if bad.any():
        i = int(np.argmax(bad))
        r.fail(f"markers.vertex_indices[{i}]",
               f"expected an index below {n_vertices} (vertices of {cap.generic_head}), "
               f"got {cap.markers.vertex_indices[i]}")
    labels = cap.extra.get("generic_head_labels")
    if labels is not None:
        p = cap.root / labels
        if not p.is_file():
            r.fail("extra.generic_head_labels", f"file not found: {p}")
        w, h = png_size(p)
        if w != h:
            r.fail("extra.generic_head_labels", f"{p}: expected a square UV label map, got "
                                                f"{w}x{h}")
    for e in cap.all_expressions:
        table = "frames" if e in cap.expressions else "extra.held_out.frames"
        for v in VIEWS:
            cam = cap.cameras[v]
            for k, rel in cap.frames[e][v].items():
                p = cap.root / rel
                field_path = f"{table}.{e}.{v}.{k}"
                if not p.is_file():
                    r.fail(field_path, f"file not found: {p}")
                w, h = exr_size(p) if k == "exr" else png_size(p)
                if (w, h) != (cam.width, cam.height):
                    r.fail(field_path, f"{p}: expected {cam.width}x{cam.height} "
                                       f"pixels (cameras.{v}), got {w}x{h}")
