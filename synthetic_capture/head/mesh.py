"""A UV-parameterised triangle mesh and what is computed on it.

The mesh lives in UV space: its vertices are UV points, its faces counter-clockwise in UV
(u right, v up), which is outward on the head. The back seam is the pair of lines u = 0 and
u = 1 (the same points on the head) and the line v = 1 is one point, the crown: vertices there
are *welded* for normals. The mesh covers the whole UV square, so every texel of a (T, T) UV map
lies in a triangle and UV maps of per-vertex quantities are barycentric interpolation, as a
renderer's shading normals are.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


def zip_rows(a_idx: np.ndarray, ua: np.ndarray, b_idx: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """Triangulate the strip between a lower row (indices a_idx at sorted u ua) and an upper row.

    Faces (F, 3) int64, counter-clockwise in UV. Advancing always the row whose next vertex has
    the smaller u gives the triangular lattice when the rows interleave.
    """
    ev_u = np.concatenate([ua[1:], ub[1:]])
    is_a = np.concatenate([np.ones(len(ua) - 1, bool), np.zeros(len(ub) - 1, bool)])
    order = np.lexsort((~is_a, ev_u))            # by u; on ties advance the lower row first
    is_a = is_a[order]
    i = np.concatenate([[0], np.cumsum(is_a)])[:-1]
    j = np.concatenate([[0], np.cumsum(~is_a)])[:-1]
    f = np.where(is_a[:, None],
                 np.stack([a_idx[i], a_idx[np.minimum(i + 1, len(ua) - 1)], b_idx[j]], 1),
                 np.stack([a_idx[i], b_idx[np.minimum(j + 1, len(ub) - 1)], b_idx[j]], 1))
    return f.astype(np.int64)


def rows_mesh(rows_u: list[np.ndarray], row_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """UV vertices (V, 2) and faces (F, 3) of rows of constant v (each row's sorted u from 0 to 1)."""
    counts = np.array([len(r) for r in rows_u])
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    uv = np.concatenate([np.stack([r, np.full(len(r), v)], 1) for r, v in zip(rows_u, row_v)])
    faces = [zip_rows(np.arange(start[k], start[k + 1]), rows_u[k],
                      np.arange(start[k + 1], start[k + 2]), rows_u[k + 1])
             for k in range(len(rows_u) - 1)]
    return uv, np.concatenate(faces)


def edges_of(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (E, 2) (smaller index first) and, per face, the index of its
    edges (v0 v1), (v1 v2), (v2 v0): (F, 3)."""
    e = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], 1).reshape(-1, 2)
    e = np.sort(e, axis=1)
    key = e[:, 0] * (int(faces.max()) + 1) + e[:, 1]
    uniq, inv = np.unique(key, return_inverse=True)
    n = int(faces.max()) + 1
    return np.stack([uniq // n, uniq % n], 1), inv.reshape(-1, 3)


def refine(uv: np.ndarray, faces: np.ndarray, too_long, shorter_diagonal, rounds: int = 12):
    """Split every edge for which ``too_long(uv, a, b)`` (vertex index arrays a, b) is true at
    its UV midpoint, keeping the mesh conforming (a face with 1, 2 or 3 split edges becomes 2, 3
    or 4 faces, orientation kept), until no edge is too long. ``shorter_diagonal(uv, p, q, r, s)``
    says, for quads p-q-r-s (vertex index arrays), whether the diagonal q-s is shorter than p-r."""
    fresh = np.ones(len(faces), bool)                 # faces whose edges are not yet checked
    for _ in range(rounds):
        edges, fe = edges_of(faces)
        check = np.zeros(len(edges), bool)
        check[fe[fresh].ravel()] = True
        ci = np.flatnonzero(check)
        split = np.zeros(len(edges), bool)
        split[ci] = too_long(uv, edges[ci, 0], edges[ci, 1])
        if not np.any(split):
            return uv, faces
        mid = np.full(len(edges), -1, np.int64)
        mid[split] = len(uv) + np.arange(int(split.sum()))
        uv = np.concatenate([uv, 0.5 * (uv[edges[split, 0]] + uv[edges[split, 1]])])
        m = mid[fe]                                   # (F, 3) midpoint of edge k or -1
        k = (m >= 0).sum(1)
        out = [faces[k == 0]]
        # one split edge: rotate it to position 0
        f1, m1 = faces[k == 1], m[k == 1]
        r = np.argmax(m1 >= 0, axis=1)
        f1, m1 = _rotate(f1, r), _rotate(m1, r)
        out += [np.stack([f1[:, 0], m1[:, 0], f1[:, 2]], 1), np.stack([m1[:, 0], f1[:, 1], f1[:, 2]], 1)]
        # two split edges: rotate the unsplit one to position 2
        f2, m2 = faces[k == 2], m[k == 2]
        r = (np.argmax(m2 < 0, axis=1) + 1) % 3
        f2, m2 = _rotate(f2, r), _rotate(m2, r)
        a, b, c, p, q = f2[:, 0], f2[:, 1], f2[:, 2], m2[:, 0], m2[:, 1]
        out.append(np.stack([p, b, q], 1))
        qs = shorter_diagonal(uv, a, p, q, c)                  # diagonal p-c shorter than a-q?
        out.append(np.where(qs[:, None], np.stack([a, p, c], 1), np.stack([a, p, q], 1)))
        out.append(np.where(qs[:, None], np.stack([p, q, c], 1), np.stack([a, q, c], 1)))
        # three split edges: four faces
        f3, m3 = faces[k == 3], m[k == 3]
        a, b, c, p, q, s = f3[:, 0], f3[:, 1], f3[:, 2], m3[:, 0], m3[:, 1], m3[:, 2]
        out += [np.stack([a, p, s], 1), np.stack([p, b, q], 1), np.stack([s, q, c], 1), np.stack([p, q, s], 1)]
        fresh = np.concatenate([np.zeros(len(out[0]), bool)] + [np.ones(len(o), bool) for o in out[1:]])
        faces = np.concatenate(out)
    return uv, faces


def rows_differ(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) bool: rows of a (N, 3) that differ from b's (faster than np.any(a != b, axis=1))."""
    return (a[:, 0] != b[:, 0]) | (a[:, 1] != b[:, 1]) | (a[:, 2] != b[:, 2])


def _rotate(a: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Rotate each row of a (N, 3) left by r (N,) places."""
    idx = (np.arange(3)[None, :] + r[:, None]) % 3
    return np.take_along_axis(a, idx, axis=1)


@dataclass
class UVMesh:
    """uv : (V, 2) float64; faces : (F, 3) int64; weld : (V,) int64 vertex each one is welded to."""

    uv: np.ndarray
    faces: np.ndarray
    weld: np.ndarray

    @classmethod
    def build(cls, uv: np.ndarray, faces: np.ndarray) -> "UVMesh":
        """Order vertices by (v, u), drop unused ones, and weld the seam and the crown."""
        used = np.zeros(len(uv), bool)
        used[faces.ravel()] = True
        order = np.lexsort((uv[:, 0], uv[:, 1]))
        order = order[used[order]]
        remap = np.full(len(uv), -1, np.int64)
        remap[order] = np.arange(len(order))
        uv, faces = uv[order], remap[faces]
        weld = np.arange(len(uv), dtype=np.int64)
        left = np.flatnonzero(uv[:, 0] == 0.0)
        right = np.flatnonzero(uv[:, 0] == 1.0)
        pos = np.searchsorted(uv[left, 1], uv[right, 1])
        pos = np.clip(pos, 0, len(left) - 1)
        same = uv[left[pos], 1] == uv[right, 1]
        weld[right[same]] = left[pos[same]]
        crown = np.flatnonzero(uv[:, 1] == 1.0)
        weld[crown] = crown[0]
        weld = weld[weld]
        return cls(uv, faces, weld)

    @property
    def n_vertices(self) -> int:
        return len(self.uv)

    @cached_property
    def _gather(self):
        """Sparse (V, F) matrix summing each face's normal into its (welded) corners."""
        from scipy.sparse import csr_matrix
        f = self.faces
        rows = self.weld[f].ravel()
        cols = np.repeat(np.arange(len(f)), 3)
        A = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(self.uv), len(f)))
        return A

    def face_normals(self, P: np.ndarray, base_P: np.ndarray | None = None,
                     base_fn: np.ndarray | None = None) -> np.ndarray:
        """Face normals times twice the area, (F, 3); recomputed only for faces with a vertex
        that differs from base_P if base_P and its face normals base_fn are given."""
        f = self.faces
        if base_P is None:
            a = P[f[:, 0]]
            return np.cross(P[f[:, 1]] - a, P[f[:, 2]] - a)
        moved = rows_differ(P, base_P)
        fi = np.flatnonzero(moved[f[:, 0]] | moved[f[:, 1]] | moved[f[:, 2]])
        fn = base_fn.copy()
        if fi.size:
            g = f[fi]
            a = P[g[:, 0]]
            fn[fi] = np.cross(P[g[:, 1]] - a, P[g[:, 2]] - a)
        return fn

    def vertex_normals(self, P: np.ndarray | None = None, fn: np.ndarray | None = None) -> np.ndarray:
        """Area-weighted unit vertex normals (V, 3) float64, equal across welded vertices, of
        positions P (or from face normals fn). Away from welds:
        facedetail.formats.mesh_io.vertex_normals."""
        if fn is None:
            fn = self.face_normals(P)
        n = (self._gather @ fn)[self.weld]
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    def texel_lookup(self, T: int, chunk: int = 150_000) -> tuple[np.ndarray, np.ndarray]:
        """For a (T, T) UV map (row 0 is v = 0, texel centres at (k + 0.5) / T): the face each
        texel centre lies in, (T, T) int32, and its barycentric weights, (T, T, 3) float32."""
        face, bary = texel_faces(self.uv, self.faces, T, chunk)
        if np.any(face < 0):
            raise RuntimeError(f"texel_lookup: {int(np.sum(face < 0))} texels outside the UV mesh")
        return face.reshape(T, T), bary.reshape(T, T, 3)


def texel_faces(uv: np.ndarray, faces: np.ndarray, T: int, chunk: int = 150_000):
    """The triangle of every texel centre of a (T, T) map of the layout uv (V, 2), faces (F, 3):
    (face (T*T,) int32, -1 where no triangle covers it; bary (T*T, 3) float32, its weights,
    summing to 1 where covered, 0 elsewhere)."""
    face = np.full(T * T, -1, np.int32)
    bary = np.zeros((T * T, 3), np.float32)
    tri = uv[faces] * T - 0.5                                 # texel-centre units
    lo = np.clip(np.ceil(tri.min(1) - 1e-9), 0, T - 1).astype(np.int64)
    hi = np.clip(np.floor(tri.max(1) + 1e-9), 0, T - 1).astype(np.int64)
    w = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    h = np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    for s in range(0, len(tri), chunk):
        sl = slice(s, s + chunk)
        cnt = w[sl] * h[sl]
        t = np.repeat(np.arange(s, min(s + chunk, len(tri))), cnt)
        k = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        col = lo[t, 0] + k % w[t]
        row = lo[t, 1] + k // w[t]
        bc = barycentric(tri[t], np.stack([col, row], 1).astype(np.float64))
        inside = np.all(bc >= -1e-9, axis=1)
        idx = row[inside] * T + col[inside]
        face[idx] = t[inside]
        bary[idx] = np.clip(bc[inside], 0.0, 1.0)
    covered = face >= 0
    bary[covered] /= bary[covered].sum(1, keepdims=True)
    return face, bary


def barycentric(tri: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (N, 3) of points p (N, 2) in triangles tri (N, 3, 2)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    den = np.where(np.abs(den) < 1e-300, 1e-300, den)
    wb = (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / den
    wc = (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / den
    return np.stack([1.0 - wb - wc, wb, wc], 1)


def sample_vertices(values: np.ndarray, tri_vertices: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Barycentric interpolation of per-vertex values (V, C) at texels whose triangles have
    vertices tri_vertices (..., 3) and weights bary (..., 3) -> (..., C) float32."""
    vals = np.asarray(values, np.float32)
    out = vals[tri_vertices[..., 0]] * bary[..., 0:1]
    out += vals[tri_vertices[..., 1]] * bary[..., 1:2]
    out += vals[tri_vertices[..., 2]] * bary[..., 2:3]
    return out
