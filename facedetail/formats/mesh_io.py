"""Triangle meshes with UVs as binary PLY (via trimesh), written atomically.

vertices : (V, 3) float64 mm; faces : (F, 3) int64; uv : (V, 2) float64 in [0, 1], v up.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from facedetail.errors import InputError
from facedetail.formats.atomic import write_bytes


@dataclass
class TriMesh:
    """A triangle mesh: vertices (V, 3) float64 mm, faces (F, 3) int64, uv (V, 2) or None."""

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None

    def vertex_normals(self) -> np.ndarray:
        """Area-weighted unit vertex normals, (V, 3) float64."""
        return vertex_normals(self.vertices, self.faces)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals. vertices (V, 3), faces (F, 3) -> (V, 3) float64."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # |fn| = 2 * area
    n = np.stack([sum(np.bincount(f[:, k], fn[:, c], minlength=len(v)) for k in range(3))
                  for c in range(3)], axis=1)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.maximum(length, 1e-300)


def ply_bytes(mesh: TriMesh, normals: np.ndarray | None = None) -> bytes:
    """Binary little-endian PLY: float32 x y z [nx ny nz] [u v], uchar/int32 face lists.

    Mitsuba's PLY loader reads the same property names (u, v and nx, ny, nz).
    """
    v = np.asarray(mesh.vertices)
    f = np.asarray(mesh.faces)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    cols = [v[:, 0], v[:, 1], v[:, 2]]
    if normals is not None:
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
        cols += [normals[:, 0], normals[:, 1], normals[:, 2]]
    if mesh.uv is not None:
        fields += [("u", "<f4"), ("v", "<f4")]
        cols += [mesh.uv[:, 0], mesh.uv[:, 1]]
    vert = np.empty(len(v), dtype=fields)
    for (name, _), col in zip(fields, cols):
        vert[name] = col
    face = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"] = 3
    face["i"] = f
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(v)}"]
    header += [f"property float {name}" for name, _ in fields]
    header += [f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]
    return ("\n".join(header) + "\n").encode("ascii") + vert.tobytes() + face.tobytes()


def write_ply(path: str | os.PathLike, mesh: TriMesh, normals: np.ndarray | None = None) -> None:
    """Write ``mesh`` (and optional per-vertex normals (V, 3)) as binary PLY, atomically."""
    write_bytes(path, ply_bytes(mesh, normals))


_PLY_SCALARS = {"float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8",
                "uchar": "u1", "uint8": "u1", "int": "<i4", "int32": "<i4", "uint": "<u4",
                "uint32": "<u4"}


def write_vertices_ply(path: str | os.PathLike, vertices: np.ndarray,
                       normals: np.ndarray | None = None) -> None:
    """Write vertices (V, 3) (and normals (V, 3)) alone as a binary PLY point set, atomically:
    the same layout as ply_bytes with no faces (a mesh whose faces are kept elsewhere)."""
    empty = TriMesh(np.asarray(vertices), np.zeros((0, 3), np.int64))
    write_bytes(path, ply_bytes(empty, normals))


def read_vertices_ply(path: str | os.PathLike) -> TriMesh:
    """Read a PLY written by write_vertices_ply or write_ply: its vertices (V, 3) float64 and
    its faces ((0, 3) for a point set) and uv. Raises InputError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), None, "file not found (expected a PLY of vertices)")
    mesh = _read_simple_ply(path.read_bytes(), faces_needed=False)
    if mesh is None:
        raise InputError(str(path), None, "expected a binary little-endian PLY as "
                                          "facedetail writes it (x, y, z vertex properties)")
    return mesh


def _read_simple_ply(data: bytes, faces_needed: bool = True) -> TriMesh | None:
    """The layout ply_bytes writes (binary little-endian, scalar vertex properties, triangles
    as one ``list uchar int|uint`` property), read with numpy; None for any other layout (and,
    with ``faces_needed``, for one without faces)."""
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        return None
    lines = data[:end].decode("ascii", "replace").split("\n")[1:]
    if not lines or lines[0].strip() != "format binary_little_endian 1.0":
        return None
    elements: list = []
    for line in lines[1:]:
        w = line.split()
        if not w or w[0] in ("comment", "obj_info"):
            continue
        if w[0] == "element" and len(w) == 3:
            elements.append((w[1], int(w[2]), []))
        elif w[0] == "property" and elements:
            elements[-1][2].append(w[1:])
        else:
            return None
    if [e[0] for e in elements] != ["vertex", "face"]:
        return None
    (_, nv, vprops), (_, nf, fprops) = elements
    if any(len(p) != 2 or p[0] not in _PLY_SCALARS for p in vprops) or \
            fprops != [["list", "uchar", fprops[0][2] if fprops else "", "vertex_indices"]] or \
            fprops[0][2] not in ("int", "int32", "uint", "uint32"):
        return None
    vdt = np.dtype([(p[1], _PLY_SCALARS[p[0]]) for p in vprops])
    fdt = np.dtype([("n", "u1"), ("i", _PLY_SCALARS[fprops[0][2]], (3,))])
    body = memoryview(data)[end + len(b"end_header\n"):]
    if len(body) != nv * vdt.itemsize + nf * fdt.itemsize or not {"x", "y", "z"} <= set(vdt.names):
        return None
    vert = np.frombuffer(body, vdt, nv)
    face = np.frombuffer(body, fdt, nf, offset=nv * vdt.itemsize)
    if (nf == 0 and faces_needed) or (face["n"] != 3).any():
        return None
    xyz = np.stack([vert[c] for c in "xyz"], axis=1).astype(np.float64)
    uv = np.stack([vert["u"], vert["v"]], axis=1).astype(np.float64) \
        if {"u", "v"} <= set(vdt.names) else None
    faces = face["i"].astype(np.int64).reshape(-1, 3)
    if nf and (faces.min() < 0 or faces.max() >= nv):
        return None
    return TriMesh(xyz, faces, uv)


def read_ply(path: str | os.PathLike) -> TriMesh:
    """Read a PLY triangle mesh (vertex order kept). Raises InputError naming the file.

    Our own layout (ply_bytes) is read directly with numpy; anything else goes through trimesh."""
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), None, "file not found (expected a PLY mesh)")
    data = path.read_bytes()
    mesh = _read_simple_ply(data)
    if mesh is not None:
        return mesh
    try:
        tm = trimesh.load(io.BytesIO(data), file_type="ply", process=False,
                          maintain_order=True)
    except Exception as exc:
        raise InputError(str(path), None, f"not a readable PLY mesh ({exc})") from None
    if not isinstance(tm, trimesh.Trimesh) or len(tm.faces) == 0:
        raise InputError(str(path), None, "expected a triangle mesh with faces")
    raw = tm.metadata.get("_ply_raw", {}).get("vertex", {}).get("data")
    uv = getattr(tm.visual, "uv", None)
    names = (raw.dtype.names or ()) if hasattr(raw, "dtype") else (raw or {}).keys()
    if uv is None and raw is not None and {"u", "v"} <= set(names):
        uv = np.stack([raw["u"], raw["v"]], axis=1)
    return TriMesh(np.asarray(tm.vertices, np.float64), np.asarray(tm.faces, np.int64),
                   None if uv is None else np.asarray(uv, np.float64))
