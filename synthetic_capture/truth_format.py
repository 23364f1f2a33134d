"""The truth folder of a synthetic dataset: its writer (the capture) and its reader (validation).

The method (``facedetail``) never opens this folder. Layout, under ``DATASET/truth/``::

    truth.json                 generator config and seed, package versions, each expression's
                               role and controls, true 3D marker positions, file hashes
    albedo.exr                 UV space (T, T): ``albedo`` (composited, linear RGB), one
                               ``layers.<name>`` per albedo layer, ``labels`` (region codes as
                               float), ``uv_mask`` (1 where the UV layout has a triangle)
    <expr>/<view>.exr          per view (H, W), at the pixel centres: ``normal`` (world, unit),
                               ``position`` (mm), ``depth`` (z along the camera's +z, mm, not the
                               ray distance), ``uv``, ``albedo``, ``labels`` (codes as float,
                               0 = background), ``coverage`` (hit fraction of the RGB samples)
    <expr>/uv_maps.exr         UV space (T, T): ``height`` (wrinkle height, mm, detailed − smooth
                               along the smooth normal), ``normal_detailed`` and ``normal_smooth``
                               (world-space unit normals), 0 outside uv_mask. What follows from
                               these is not stored but derived by the reader (UVTruth): the true
                               NDM ``ndm_true`` = normal_detailed(expr) − normal_detailed(neutral)
                               (raw 3-vectors, world space, not renormalised, 0 outside
                               uv_mask), the wrinkles' own NDM ``ndm_wrinkle`` = normal_detailed −
                               normal_smooth, and ``mask`` (albedo.exr's uv_mask)
    topology.ply               the subject's mesh: its faces and uv, at the neutral's detailed
                               vertices (vertex normals); every expression shares its faces
    <expr>/detailed.ply        the expression's vertices with wrinkles (and vertex normals), in
                               topology.ply's vertex order, as a PLY point set (no faces)
    <expr>/smooth.ply          the same expression without wrinkles

Region codes are those of ``truth.json["region_codes"]``. Every per-pixel float layer is float32
EXR; masks are returned as bool beside the arrays by the reader.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from facedetail.errors import InputError
from facedetail.formats.atomic import write_json
from facedetail.formats.exr import read_exr, write_exr
from facedetail.formats.mesh_io import (
    TriMesh,
    read_ply,
    read_vertices_ply,
    write_ply,
    write_vertices_ply,
)
from facedetail.formats.recon_format import file_sha256

TRUTH_DIR = "truth"
TRUTH_FILE = "truth.json"
SCHEMA_VERSION = 1
VIEW_LAYERS = ("normal", "position", "depth", "uv", "albedo", "labels", "coverage")
UV_LAYERS = ("height", "normal_detailed", "normal_smooth")     # stored; see UVTruth


def view_file(expr: str, view: str) -> str:
    return f"{TRUTH_DIR}/{expr}/{view}.exr"


def uv_maps_file(expr: str) -> str:
    return f"{TRUTH_DIR}/{expr}/uv_maps.exr"


def mesh_file(expr: str, kind: str) -> str:
    return f"{TRUTH_DIR}/{expr}/{kind}.ply"


ALBEDO_FILE = f"{TRUTH_DIR}/albedo.exr"
TOPOLOGY_FILE = f"{TRUTH_DIR}/topology.ply"


# --------------------------------------------------------------------------------------------
# Writing


def write_view(root: Path, expr: str, view: str, layers: dict[str, np.ndarray]) -> None:
    """Write one view's truth layers (exactly VIEW_LAYERS)."""
    if set(layers) != set(VIEW_LAYERS):
        raise ValueError(f"write_view: expected layers {VIEW_LAYERS}, got {sorted(layers)}")
    write_exr(Path(root) / view_file(expr, view), {k: layers[k] for k in VIEW_LAYERS})


def uv_maps(geometry) -> dict[str, np.ndarray]:
    """The stored UV-space truth (UV_LAYERS) of one expression from its ExpressionGeometry."""
    mask = np.asarray(geometry.uv_mask, bool)
    out = {"height": np.asarray(geometry.height_uv, np.float32),
           "normal_detailed": np.asarray(geometry.normals_detailed_uv, np.float32),
           "normal_smooth": np.asarray(geometry.normals_smooth_uv, np.float32)}
    if not mask.all():
        out = {k: np.where(mask if v.ndim == 2 else mask[..., None], v, 0).astype(np.float32)
               for k, v in out.items()}
    return out


def write_uv_maps(root: Path, expr: str, maps: dict[str, np.ndarray]) -> None:
    write_exr(Path(root) / uv_maps_file(expr), {k: maps[k] for k in UV_LAYERS})


def write_meshes(root: Path, expr: str, faces, uv, detailed, smooth, normals_detailed=None,
                 normals_smooth=None, topology: bool = False) -> None:
    """detailed.ply and smooth.ply of one expression: its vertices (V, 3) float32 (0.02 µm at
    the head's size) and vertex normals, the given (V, 3) ones (the head's own, those that
    shaded the render), else area-weighted ones. The faces and uv, the same for every
    expression, go once into topology.ply, with this expression's detailed mesh, when
    ``topology`` (the neutral's)."""
    for kind, v, n in (("detailed", detailed, normals_detailed),
                       ("smooth", smooth, normals_smooth)):
        mesh = TriMesh(np.asarray(v, np.float64), np.asarray(faces, np.int64), np.asarray(uv))
        n = mesh.vertex_normals() if n is None else n
        write_vertices_ply(Path(root) / mesh_file(expr, kind), mesh.vertices, n)
        if topology and kind == "detailed":
            write_ply(Path(root) / TOPOLOGY_FILE, mesh, n)


def write_albedo(root: Path, albedo: np.ndarray, layers: dict[str, np.ndarray],
                 labels: np.ndarray, uv_mask: np.ndarray) -> None:
    out = {"albedo": albedo, **{f"layers.{k}": v for k, v in layers.items()},
           "labels": labels.astype(np.float32), "uv_mask": uv_mask.astype(np.float32)}
    write_exr(Path(root) / ALBEDO_FILE, out)


def file_hashes(root: Path, exclude: tuple[str, ...] = ()) -> dict[str, str]:
    """sha256 (bare hex, facedetail's file_sha256) of every regular file under ``root``
    (relative POSIX paths), hidden files and ``exclude`` left out, sorted by path."""
    root = Path(root)
    out = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if (not path.is_file() or any(part.startswith(".") for part in path.relative_to(root).parts)
                or rel in exclude):
            continue
        out[rel] = file_sha256(path)
    return out


def write_truth_json(root: Path, doc: dict) -> None:
    """Write truth.json with ``files``: the hashes of every file of the dataset written so far
    (capture.json, frames, the head, the truth), itself and COMPLETE excepted."""
    doc = dict(doc, schema_version=SCHEMA_VERSION,
               files=file_hashes(root, exclude=(f"{TRUTH_DIR}/{TRUTH_FILE}", "COMPLETE")))
    write_json(Path(root) / TRUTH_DIR / TRUTH_FILE, doc)


# --------------------------------------------------------------------------------------------
# Reading


@dataclass
class ViewTruth:
    """normal, position (H, W, 3); depth (H, W); uv (H, W, 2); albedo (H, W, 3); labels (H, W)
    uint8; coverage (H, W) float32; mask (H, W) bool (a surface at the pixel centre)."""

    normal: np.ndarray
    position: np.ndarray
    depth: np.ndarray
    uv: np.ndarray
    albedo: np.ndarray
    labels: np.ndarray
    coverage: np.ndarray
    mask: np.ndarray


@dataclass
class UVTruth:
    """height (T, T) mm; normal_detailed, normal_smooth (T, T, 3); mask (T, T) bool;
    neutral_detailed (T, T, 3): the neutral's normal_detailed (for the true NDM)."""

    height: np.ndarray
    normal_detailed: np.ndarray
    normal_smooth: np.ndarray
    mask: np.ndarray
    neutral_detailed: np.ndarray = field(repr=False)

    @property
    def ndm_true(self) -> np.ndarray:
        """The true NDM, normal_detailed − the neutral's normal_detailed (T, T, 3), raw
        3-vectors (not renormalised), 0 outside mask (thesis 3.3: NDM = NM_exp − NM_neu)."""
        return (self.normal_detailed - self.neutral_detailed) * self.mask[..., None]

    @property
    def ndm_wrinkle(self) -> np.ndarray:
        """The wrinkles' own NDM, normal_detailed − normal_smooth (T, T, 3), 0 outside mask."""
        return (self.normal_detailed - self.normal_smooth) * self.mask[..., None]


class Truth:
    """The truth of a dataset. ``read_truth(root)`` builds it and checks truth.json."""

    def __init__(self, root: Path, doc: dict):
        self.root = Path(root)
        self.doc = doc
        self.file = str(self.root / TRUTH_DIR / TRUTH_FILE)
        self._uv_base = None
        self._topology = None

    @property
    def neutral(self) -> str:
        return self.doc["neutral"]

    @property
    def expressions(self) -> list[str]:
        """Every rendered expression: the prototypes (neutral first), then the held-out ones."""
        return list(self.doc["expression_order"])

    @property
    def prototypes(self) -> list[str]:
        return [e for e in self.expressions if self.doc["expressions"][e]["role"] == "prototype"]

    @property
    def held_out(self) -> list[str]:
        return [e for e in self.expressions if self.doc["expressions"][e]["role"] == "held_out"]

    @property
    def marker_ids(self) -> list[str]:
        return list(self.doc["markers"]["ids"])

    @property
    def seed(self) -> int:
        return int(self.doc["seed"])

    def controls(self, expr: str) -> dict[str, float]:
        return dict(self._expr(expr)["controls"])

    def markers_mm(self, expr: str) -> np.ndarray:
        """True 3D marker centres of ``expr`` (M, 3) float64 mm, in marker_ids order."""
        return np.asarray(self._expr(expr)["markers_mm"], np.float64)

    def _expr(self, expr: str) -> dict:
        if expr not in self.doc["expressions"]:
            raise InputError(self.file, "expressions", f"no expression {expr!r} (have "
                             f"{', '.join(self.expressions)})")
        return self.doc["expressions"][expr]

    def _layers(self, rel: str, names) -> dict[str, np.ndarray]:
        layers = read_exr(self.root / rel)
        missing = [n for n in names if n not in layers]
        if missing:
            raise InputError(str(self.root / rel), None, f"missing layers {missing}")
        return layers

    def view(self, expr: str, view: str) -> ViewTruth:
        self._expr(expr)
        lay = self._layers(view_file(expr, view), VIEW_LAYERS)
        labels = np.rint(lay["labels"]).astype(np.uint8)
        return ViewTruth(lay["normal"], lay["position"], lay["depth"], lay["uv"], lay["albedo"],
                         labels, lay["coverage"], labels > 0)

    def uv_maps(self, expr: str) -> UVTruth:
        self._expr(expr)
        lay = self._layers(uv_maps_file(expr), UV_LAYERS)
        if self._uv_base is None:  # the neutral's normals and the layout's mask, read once
            neu = lay if expr == self.neutral else \
                self._layers(uv_maps_file(self.neutral), UV_LAYERS)
            self._uv_base = (neu["normal_detailed"],
                             read_exr(self.root / ALBEDO_FILE)["uv_mask"] > 0.5)
        neutral_detailed, mask = self._uv_base
        return UVTruth(lay["height"], lay["normal_detailed"], lay["normal_smooth"], mask,
                       neutral_detailed)

    def mesh(self, expr: str, kind: str = "detailed") -> TriMesh:
        """The expression's ``detailed`` or ``smooth`` mesh (vertex order of the subject)."""
        if kind not in ("detailed", "smooth"):
            raise ValueError(f"mesh: kind must be 'detailed' or 'smooth', got {kind!r}")
        self._expr(expr)
        path = self.root / mesh_file(expr, kind)
        mesh = read_vertices_ply(path)
        if len(mesh.faces):                  # a dataset from before topology.ply: whole meshes
            return mesh
        topo = self.topology()
        if len(mesh.vertices) != len(topo.vertices):
            raise InputError(str(path), None, f"expected {len(topo.vertices)} vertices like "
                                              f"{TOPOLOGY_FILE}, got {len(mesh.vertices)}")
        return TriMesh(mesh.vertices, topo.faces, topo.uv)

    def topology(self) -> TriMesh:
        """The subject's mesh (topology.ply, read once): its faces and uv, at the neutral."""
        if self._topology is None:
            self._topology = read_ply(self.root / TOPOLOGY_FILE)
        return self._topology

    def albedo(self) -> dict[str, np.ndarray]:
        """UV-space ``albedo`` (T, T, 3), ``layers`` (name -> (T, T, 3)), ``labels`` (T, T)
        uint8 and ``uv_mask`` (T, T) bool."""
        lay = read_exr(self.root / ALBEDO_FILE)
        return {"albedo": lay["albedo"],
                "layers": {k.split(".", 1)[1]: v for k, v in lay.items()
                           if k.startswith("layers.")},
                "labels": np.rint(lay["labels"]).astype(np.uint8),
                "uv_mask": lay["uv_mask"] > 0.5}

    def verify(self) -> list[str]:
        """Paths whose sha256 differs from truth.json's ``files`` (or that are missing)."""
        now = file_hashes(self.root, exclude=(f"{TRUTH_DIR}/{TRUTH_FILE}", "COMPLETE"))
        want = self.doc["files"]
        return sorted(p for p in want if now.get(p) != want[p])


def read_truth(root: str | os.PathLike) -> Truth:
    """Read ``root/truth/truth.json`` and check its fields; raises InputError naming them."""
    root = Path(root)
    path = root / TRUTH_DIR / TRUTH_FILE
    if not path.is_file():
        raise InputError(str(path), None, "file not found (expected the truth of a synthetic "
                                          "dataset)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(str(path), None, f"not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema_version") != SCHEMA_VERSION:
        raise InputError(str(path), "schema_version",
                         f"expected {SCHEMA_VERSION}, got {doc.get('schema_version')!r}"
                         if isinstance(doc, dict) else "expected a JSON object")
    for key in ("neutral", "expression_order", "expressions", "markers", "files", "seed"):
        if key not in doc:
            raise InputError(str(path), key, "required field is missing")
    for e in doc["expression_order"]:
        ent = doc["expressions"].get(e)
        if not isinstance(ent, dict) or {"role", "controls", "markers_mm"} - set(ent):
            raise InputError(str(path), f"expressions.{e}",
                             "expected an object with role, controls and markers_mm")
        if len(ent["markers_mm"]) != len(doc["markers"]["ids"]):
            raise InputError(str(path), f"expressions.{e}.markers_mm",
                             f"expected {len(doc['markers']['ids'])} positions, got "
                             f"{len(ent['markers_mm'])}")
    return Truth(root, doc)
