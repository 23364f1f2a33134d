"""Read and check every file of a head package, into the harness frame (nothing is written).

Checks, each one InputError naming the file (or head.toml) and the field: meshes readable,
finite, with UVs inside [0, 1] (the neutral), no degenerate face (a repeated corner, zero area
in UV, or zero area in 3D between three distinct points: a pole's fan, two corners on one
point, is allowed), every blendshape, expression and identity of the neutral's topology (same
positions and triangles), a plausible size for a head in the stated units, landmarks and
markers on the mesh, the albedo an RGB(A) square image, every displacement map finite and of
the texture's size.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from facedetail.errors import InputError

from ..head.mesh import UVMesh
from . import align
from .meshfile import RawMesh, read_mesh
from .spec import PackageSpec
from .texels import locate_uv

DEFAULT_TEXTURE = 2048
UV_TOLERANCE = 1e-6


@dataclass
class Loaded:
    """A checked package in the harness frame. mesh: the coarse UVMesh (uv (V, 2), faces
    (F, 3), weld (V,)); neutral and every shape (V, 3) float64 mm; landmarks: id -> (3,) mm on
    the neutral; markers: id -> vertex index (only those the package gives); albedo (T, T, 3)
    linear float32 or None and displacement maps (T, T) float32 mm, row 0 at v = 0."""

    spec: PackageSpec
    raw: RawMesh
    mesh: UVMesh
    frame: align.Frame
    neutral: np.ndarray
    shapes: dict
    identities: dict
    landmarks: dict
    markers: dict
    texture_size: int
    albedo: np.ndarray | None = None
    displacement: dict = field(default_factory=dict)


def _finite(raw: RawMesh, path: Path) -> None:
    bad = ~np.isfinite(raw.positions).all(1)
    if bad.any():
        k = int(np.argmax(bad))
        raise InputError(str(path), "v", f"vertex {k} is not finite ({raw.positions[k].tolist()}); "
                                         f"{int(bad.sum())} such vertices")


def _read(path: Path) -> RawMesh:
    raw = read_mesh(path)
    _finite(raw, path)
    return raw


def _check_neutral(raw: RawMesh, path: Path) -> None:
    if raw.uv is None:
        raise InputError(str(path), "vt", "the mesh has no UVs (texture coordinates); the "
                                          "harness's maps live in the mesh's UVs")
    if not np.isfinite(raw.uv).all():
        raise InputError(str(path), "vt", "UVs are not finite numbers")
    out = (raw.uv < -UV_TOLERANCE) | (raw.uv > 1.0 + UV_TOLERANCE)
    if out.any():
        k = int(np.argmax(out.any(1)))
        raise InputError(str(path), "vt", f"UVs outside [0, 1] (e.g. {raw.uv[k].tolist()}; "
                                          f"{int(out.any(1).sum())} vertices); UDIM tiles are "
                                          "not supported")
    np.clip(raw.uv, 0.0, 1.0, out=raw.uv)
    f = raw.faces
    rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    P = raw.positions[raw.pos]
    area3 = 0.5 * np.linalg.norm(np.cross(P[f[:, 1]] - P[f[:, 0]], P[f[:, 2]] - P[f[:, 0]]), axis=1)
    e = raw.uv[f[:, 1:]] - raw.uv[f[:, :1]]
    area_uv = 0.5 * np.abs(e[:, 0, 0] * e[:, 1, 1] - e[:, 0, 1] * e[:, 1, 0])
    scale = max(align.span_mm(raw.positions), 1e-300)
    pf = raw.pos_faces      # a pole (two corners on one point, distinct UVs) is allowed
    pole = (pf[:, 0] == pf[:, 1]) | (pf[:, 1] == pf[:, 2]) | (pf[:, 0] == pf[:, 2])
    flat = (area3 <= 1e-12 * scale * scale) & ~pole
    bad = rep | flat | (area_uv <= 1e-14)
    if bad.any():
        k = int(np.argmax(bad))
        kind = ("a repeated corner" if rep[k] else "zero area in 3D" if flat[k]
                else "zero area in UV")
        raise InputError(str(path), "f", f"{int(bad.sum())} degenerate faces (face {k}: {kind}); "
                                         "remove them before importing")


def _same_topology(raw: RawMesh, neutral: RawMesh, path: Path, fld: str) -> None:
    if len(raw.positions) != len(neutral.positions) or \
            raw.pos_faces.shape != neutral.pos_faces.shape or \
            not np.array_equal(raw.pos_faces, neutral.pos_faces):
        raise InputError(str(path), fld, f"topology mismatch: {len(raw.positions)} vertices and "
                                         f"{len(raw.pos_faces)} triangles, the neutral has "
                                         f"{len(neutral.positions)} and "
                                         f"{len(neutral.pos_faces)} (or they are connected "
                                         "differently)")


def _point(spec: PackageSpec, raw: RawMesh, value, fld: str):
    """(vertex index, position in file units) of a landmark or marker."""
    if isinstance(value, int):
        if value >= len(raw.positions):
            raise spec.error(fld, f"vertex {value} out of range (the neutral has "
                                  f"{len(raw.positions)} vertices, numbered from 0)")
        at = raw.pos == value
        if not at.any():
            raise spec.error(fld, f"vertex {value} is used by no face of the neutral")
        return int(np.argmax(at)), raw.positions[value]
    f, b = locate_uv(raw.uv, raw.faces, np.array([value]))
    if f[0] < 0:
        raise spec.error(fld, f"UV position {list(value)} is not on the mesh (no triangle there)")
    corners = raw.faces[f[0]]
    P = raw.positions[raw.pos[corners]]
    v = int(corners[np.argmax(b[0])])
    return v, b[0] @ P


def _frame(spec: PackageSpec, lm_file: dict) -> align.Frame:
    s = spec.scale
    if spec.align == "none":
        return align.Frame(s)
    if spec.align == "transform":
        return align.Frame(s, align.rotation_xyz(spec.rotation_deg), np.asarray(spec.translation_mm))
    names = list(lm_file)
    R, t = align.kabsch(s * np.array([lm_file[n] for n in names]), align.target_landmarks(names))
    return align.Frame(s, R, t)


def _image(path: Path) -> np.ndarray:
    """An image file as float32 (H, W[, C]): PNG/JPEG decoded to [0, 1] (then sRGB-decoded by
    the caller), EXR as stored."""
    import cv2

    from facedetail.formats.exr import read_exr
    if path.suffix.lower() == ".exr":
        layers = read_exr(path)
        key = "RGB" if "RGB" in layers else next(iter(layers))
        return np.asarray(layers[key], np.float32)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(str(path), None, "not a readable image")
    scale = 65535.0 if img.dtype == np.uint16 else 255.0
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB if img.shape[2] == 3 else cv2.COLOR_BGRA2RGBA)
    return img.astype(np.float32) / scale


def _albedo(spec: PackageSpec) -> np.ndarray:
    from facedetail.formats.images import srgb_to_linear
    img = _image(spec.albedo)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.shape[0] != img.shape[1]:
        raise spec.error("albedo", f"{spec.albedo.name}: expected a square RGB or RGBA image, "
                                   f"got shape {img.shape}")
    if spec.texture_size and img.shape[0] != spec.texture_size:
        raise spec.error("albedo", f"{spec.albedo.name}: {img.shape[0]} x {img.shape[1]}, "
                                   f"texture_size is {spec.texture_size}")
    rgb = img[..., :3]
    if not np.isfinite(rgb).all():
        raise spec.error("albedo", f"{spec.albedo.name}: not finite everywhere")
    lin = rgb if spec.albedo.suffix.lower() == ".exr" else srgb_to_linear(rgb)
    return np.ascontiguousarray(np.clip(lin, 0.0, 1.0)[::-1], np.float32)


def _displacement(spec: PackageSpec, key: str, T: int) -> np.ndarray:
    path = spec.displacement[key]
    img = _image(path)
    if img.ndim == 3:
        img = img[..., 0]
    if img.shape != (T, T):
        raise spec.error(f"displacement.{key}", f"{path.name}: {img.shape[0]} x {img.shape[1]}, "
                                                f"expected {T} x {T} (the texture's size)")
    if not np.isfinite(img).all():
        raise spec.error(f"displacement.{key}", f"{path.name}: not finite everywhere")
    return np.ascontiguousarray(img[::-1], np.float32)


def load(spec: PackageSpec) -> Loaded:
    """Every file of the package, checked, in the harness frame (see the module docstring)."""
    raw = _read(spec.neutral)
    _check_neutral(raw, spec.neutral)
    shapes_raw = {}
    for name, path in spec.shapes.items():
        r = _read(path)
        _same_topology(r, raw, path, spec.shape_fields[name])
        shapes_raw[name] = r
    ids_raw = {}
    for name, path in spec.identities.items():
        r = _read(path)
        _same_topology(r, raw, path, f"identities.{name}")
        ids_raw[name] = r
    span = spec.scale * align.span_mm(raw.positions)
    lo, hi = align.HEAD_SPAN_MM
    if not lo <= span <= hi:
        raise spec.error("units", f"the neutral spans {span:.4g} mm with units = "
                                  f"{spec.units!r}; a head spans {lo:.0f}-{hi:.0f} mm (are the "
                                  "units right?)")
    lm_v, lm_file = {}, {}
    for k, value in spec.landmarks.items():
        lm_v[k], lm_file[k] = _point(spec, raw, value, f"landmarks.{k}")
    markers = {k: _point(spec, raw, value, f"markers.{k}")[0] for k, value in spec.markers.items()}
    frame = _frame(spec, lm_file)
    weld = raw.weld
    mesh = UVMesh(raw.uv, raw.faces, weld)
    to_v = lambda r: frame.apply(r.positions)[raw.pos]
    T = spec.texture_size
    albedo = None
    if spec.albedo is not None:
        albedo = _albedo(spec)
        T = T or albedo.shape[0]
    if T is None and spec.displacement:
        first = spec.displacement[next(iter(spec.displacement))]
        T = int(_image(first).shape[0])
    T = T or DEFAULT_TEXTURE
    disp = {k: _displacement(spec, k, T) for k in spec.displacement}
    return Loaded(spec, raw, mesh, frame, to_v(raw),
                  {k: to_v(r) for k, r in shapes_raw.items()},
                  {k: to_v(r) for k, r in ids_raw.items()},
                  {k: frame.apply(lm_file[k][None])[0] for k in lm_file}, markers, T, albedo,
                  disp)
