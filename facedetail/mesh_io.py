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

from .atomic import write_bytes
from .errors import InputError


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


def read_ply(path: str | os.PathLike) -> TriMesh:
    """Read a PLY triangle mesh (vertex order kept). Raises InputError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), None, "file not found (expected a PLY mesh)")
    try:
        tm = trimesh.load(io.BytesIO(path.read_bytes()), file_type="ply", process=False,
                          maintain_order=True)
    except Exception as exc:
        raise InputError(str(path), None, f"not a readable PLY mesh ({exc})") from None
    if not isinstance(tm, trimesh.Trimesh) or len(tm.faces) == 0:
        raise InputError(str(path), None, "expected a triangle mesh with faces")
    raw = tm.metadata.get("_ply_raw", {}).get("vertex", {}).get("data")
    uv = getattr(tm.visual, "uv", None)
    if uv is None and raw is not None and {"u", "v"} <= set(raw.dtype.names or ()):
        uv = np.stack([raw["u"], raw["v"]], axis=1)
    return TriMesh(np.asarray(tm.vertices, np.float64), np.asarray(tm.faces, np.int64),
                   None if uv is None else np.asarray(uv, np.float64))
