"""Mesh files of a head package: OBJ (own reader and writer, exact to float64) and PLY.

A mesh is read as a RawMesh: positions (P, 3) float64 (the file's ``v`` lines, file units),
and vertices = distinct (position, uv) pairs: ``pos`` (V,) int64 the position of each vertex,
``uv`` (V, 2) float64 or None, ``faces`` (F, 3) int64 into the vertices. Vertices that share a
position (a UV seam) are one point of the surface: the head welds them for normals. Vertex
order: by uv index, then position index (an OBJ written by write_obj, one ``vt`` per vertex,
reads back in its own order). Polygons are split into fans.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from facedetail.errors import InputError
from facedetail.formats.atomic import write_bytes


@dataclass
class RawMesh:
    positions: np.ndarray      # (P, 3) float64
    pos: np.ndarray            # (V,) int64
    uv: np.ndarray | None      # (V, 2) float64
    faces: np.ndarray          # (F, 3) int64 into the vertices
    pos_faces: np.ndarray      # (F, 3) int64 into the positions (the topology)

    @property
    def weld(self) -> np.ndarray:
        """(V,) int64: the lowest-numbered vertex at each vertex's position."""
        first = np.full(len(self.positions), np.iinfo(np.int64).max)
        np.minimum.at(first, self.pos, np.arange(len(self.pos)))
        return first[self.pos]


def _floats(lines: list[bytes], n: int, path: Path, what: str) -> np.ndarray:
    """(len(lines), n) float64 of the first n numbers after each line's keyword."""
    toks = b" ".join(lines).split()
    if len(toks) == len(lines) * (n + 1):          # the usual layout: exactly n numbers each
        try:
            return np.array(toks, dtype=object).reshape(-1, n + 1)[:, 1:].astype(np.float64)
        except ValueError:
            pass
    try:
        rows = [ln.split()[1:n + 1] for ln in lines]
        a = np.array(rows, dtype=np.float64)
    except ValueError:
        raise InputError(str(path), what, f"expected {n} numbers on every '{what}' line") from None
    if a.ndim != 2 or a.shape[1] != n:
        raise InputError(str(path), what, f"expected {n} numbers on every '{what}' line")
    return a


def _fast_triangles(lines: list[bytes], n_v: int, n_vt: int):
    """Triangles (F, 3, 2) when every face is a triangle of v/vt or v/vt/vn corners (the
    usual layout), read at once; None otherwise."""
    body = b" ".join(lines)
    if b"//" in body:
        return None
    first = lines[0].split()
    if len(first) != 4:
        return None
    k = first[1].count(b"/") + 1                 # numbers per corner
    if k not in (2, 3):
        return None
    toks = body.replace(b"/", b" ").split()
    w = 1 + 3 * k
    if len(toks) != len(lines) * w:
        return None
    a = np.array(toks, dtype=object).reshape(-1, w)
    if not (a[:, 0] == b"f").all():
        return None
    try:
        idx = a[:, 1:].astype(np.int64).reshape(-1, 3, k)
    except ValueError:
        return None
    v, t = idx[..., 0], idx[..., 1]
    v = np.where(v > 0, v - 1, n_v + v)
    t = np.where(t > 0, t - 1, n_vt + t)
    return np.stack([v, t], -1)


def _obj_faces(lines: list[bytes], n_v: int, n_vt: int, path: Path):
    """Triangles (F, 3, 2) of (v, vt) 0-based indices (vt -1 where absent)."""
    fast = _fast_triangles(lines, n_v, n_vt)
    if fast is not None:
        return fast
    tris = []
    for k, ln in enumerate(lines):
        corners = ln.split()[1:]
        if len(corners) < 3:
            raise InputError(str(path), "f", f"face {k}: fewer than three corners")
        vi, ti = [], []
        for c in corners:
            parts = c.split(b"/")
            try:
                a = int(parts[0])
                b = int(parts[1]) if len(parts) > 1 and parts[1] else 0
            except ValueError:
                raise InputError(str(path), "f", f"face {k}: bad corner {c.decode()!r}") from None
            vi.append(a - 1 if a > 0 else n_v + a)
            ti.append((b - 1 if b > 0 else n_vt + b) if b else -1)
        for j in range(1, len(corners) - 1):
            tris.append(((vi[0], ti[0]), (vi[j], ti[j]), (vi[j + 1], ti[j + 1])))
    return np.array(tris, np.int64).reshape(-1, 3, 2)


def read_obj(path: Path) -> RawMesh:
    data = Path(path).read_bytes()
    groups: dict[bytes, list[bytes]] = {b"v": [], b"vt": [], b"f": []}
    for ln in data.splitlines():
        key = ln[:3].split(maxsplit=1)[0] if ln[:1] in (b"v", b"f") and len(ln) > 1 else b""
        if key in groups:
            groups[key].append(ln)
    if not groups[b"v"] or not groups[b"f"]:
        raise InputError(str(path), None, "not an OBJ mesh with vertices and faces")
    P = _floats(groups[b"v"], 3, path, "v")
    T = _floats(groups[b"vt"], 2, path, "vt") if groups[b"vt"] else np.zeros((0, 2))
    tri = _obj_faces(groups[b"f"], len(P), len(T), path)
    v, t = tri[..., 0], tri[..., 1]
    if v.min() < 0 or v.max() >= len(P):
        raise InputError(str(path), "f", f"a face names vertex {int(v.max()) + 1} of {len(P)}")
    if (t < 0).any():
        if (t >= 0).any():
            raise InputError(str(path), "vt", "some faces have UVs and some do not")
        return RawMesh(P, np.arange(len(P)), None, v.copy(), v)
    if t.max() >= len(T):
        raise InputError(str(path), "f", f"a face names UV {int(t.max()) + 1} of {len(T)}")
    key = t.ravel() * (len(P) + 1) + v.ravel()
    uniq, inv = np.unique(key, return_inverse=True)
    return RawMesh(P, uniq % (len(P) + 1), T[uniq // (len(P) + 1)], inv.reshape(-1, 3), v)


def read_ply_raw(path: Path) -> RawMesh:
    from facedetail.formats.mesh_io import read_ply
    m = read_ply(path)
    P = np.asarray(m.vertices, np.float64)
    uniq, inv = np.unique(P, axis=0, return_inverse=True)   # a seam: one point, two vertices
    inv = inv.ravel()
    return RawMesh(uniq, inv.astype(np.int64), m.uv, np.asarray(m.faces, np.int64),
                   inv[np.asarray(m.faces, np.int64)])


def read_mesh(path: Path) -> RawMesh:
    """A package's OBJ or PLY mesh (InputError naming the file if unreadable)."""
    path = Path(path)
    if path.suffix.lower() == ".obj":
        return read_obj(path)
    return read_ply_raw(path)


def obj_bytes(positions: np.ndarray, uv: np.ndarray, faces_v: np.ndarray,
              faces_vt: np.ndarray, comment: str = "") -> bytes:
    """OBJ text: positions (P, 3) and uv (T, 2) at 17 significant digits (read back exactly),
    triangles as v/vt (0-based arrays (F, 3) each, written 1-based)."""
    out = [f"# {line}\n" for line in comment.splitlines()]
    fmt = "%.17g"
    v = "\n".join("v " + " ".join(fmt % c for c in row) for row in positions)
    t = "\n".join("vt " + " ".join(fmt % c for c in row) for row in uv)
    f = np.stack([faces_v + 1, faces_vt + 1], -1).reshape(len(faces_v), 6)
    fl = "\n".join("f {}/{} {}/{} {}/{}".format(*r) for r in f.tolist())
    return ("".join(out) + v + "\n" + t + "\n" + fl + "\n").encode("ascii")


def write_obj(path, positions, uv, faces_v, faces_vt, comment: str = "") -> None:
    write_bytes(path, obj_bytes(positions, uv, faces_v, faces_vt, comment))
