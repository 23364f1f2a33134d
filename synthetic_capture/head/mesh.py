"""A UV-parameterised triangle mesh made of rows of constant v, and what is computed on it.

Vertices come in rows (v constant, u increasing from 0 to 1); consecutive rows are zipped into
triangles. The rows' first and last vertices (u = 0 and u = 1) are the same point on the head
(the back seam), and the top row is one point (the crown): those are *welded* for normals.
Every texel of a (T, T) UV map lies in exactly one triangle, so UV maps of per-vertex quantities
are barycentric interpolation, the same as a renderer's shading normals.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def zip_rows(a_idx: np.ndarray, ua: np.ndarray, b_idx: np.ndarray, ub: np.ndarray):
    """Triangulate the strip between a lower row (indices a_idx, sorted u ua) and an upper row.

    Returns (faces (F, 3) int64, counter-clockwise in UV, i.e. outward on the head;
    rung_a, rung_b (F + 1,) positions in the rows of the edges between consecutive triangles).
    Advancing always the row whose next vertex has the smaller u gives the triangular lattice
    when the rows interleave.
    """
    ev_u = np.concatenate([ua[1:], ub[1:]])
    is_a = np.concatenate([np.ones(len(ua) - 1, bool), np.zeros(len(ub) - 1, bool)])
    order = np.lexsort((~is_a, ev_u))            # by u; on ties advance the lower row first
    is_a = is_a[order]
    i = np.concatenate([[0], np.cumsum(is_a)])
    j = np.concatenate([[0], np.cumsum(~is_a)])
    ia, jb = i[:-1], j[:-1]
    f = np.where(is_a[:, None],
                 np.stack([a_idx[ia], a_idx[np.minimum(ia + 1, len(ua) - 1)], b_idx[jb]], 1),
                 np.stack([a_idx[ia], b_idx[np.minimum(jb + 1, len(ub) - 1)], b_idx[jb]], 1))
    return f.astype(np.int64), i, j


@dataclass
class RowMesh:
    """Rows of vertices in UV space and their triangles.

    uv : (V, 2) float64; faces : (F, 3) int64; row_start : (R + 1,) int64 offsets of the rows;
    row_v : (R,) float64; weld : (V,) int64 index of the vertex each one is welded to.
    """

    uv: np.ndarray
    faces: np.ndarray
    row_start: np.ndarray
    row_v: np.ndarray
    weld: np.ndarray
    strip_face_start: np.ndarray            # (R,) first face of each strip (R - 1 strips + end)
    strip_rungs: list = field(repr=False)   # per strip: (rung_a, rung_b) row positions

    @classmethod
    def from_rows(cls, rows_u: list[np.ndarray], row_v: np.ndarray) -> "RowMesh":
        """Build from per-row sorted u values (each starting at 0 and ending at 1)."""
        counts = np.array([len(r) for r in rows_u])
        row_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        uv = np.concatenate([np.stack([r, np.full(len(r), v)], 1) for r, v in zip(rows_u, row_v)])
        faces, rungs, fstart = [], [], [0]
        for k in range(len(rows_u) - 1):
            a = np.arange(row_start[k], row_start[k + 1])
            b = np.arange(row_start[k + 1], row_start[k + 2])
            f, ra, rb = zip_rows(a, rows_u[k], b, rows_u[k + 1])
            faces.append(f)
            rungs.append((ra, rb))
            fstart.append(fstart[-1] + len(f))
        weld = np.arange(len(uv), dtype=np.int64)
        last = row_start[1:] - 1
        weld[last] = row_start[:-1]                       # u = 1 welds to u = 0 of its row
        weld[row_start[-2]:row_start[-1]] = row_start[-2]  # the crown row is one point
        return cls(uv, np.concatenate(faces), row_start, np.asarray(row_v, np.float64), weld,
                   np.asarray(fstart, np.int64), rungs)

    @property
    def n_vertices(self) -> int:
        return len(self.uv)

    def vertex_normals(self, P: np.ndarray) -> np.ndarray:
        """Area-weighted unit vertex normals (V, 3) float64, equal across welded vertices."""
        f = self.faces
        fn = np.cross(P[f[:, 1]] - P[f[:, 0]], P[f[:, 2]] - P[f[:, 0]])
        n = np.zeros_like(P)
        V = len(P)
        for c in range(3):
            acc = np.zeros(V)
            for k in range(3):
                acc += np.bincount(f[:, k], weights=fn[:, c], minlength=V)
            n[:, c] = np.bincount(self.weld, weights=acc, minlength=V)[self.weld]
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    def texel_lookup(self, T: int) -> tuple[np.ndarray, np.ndarray]:
        """For a (T, T) UV map (row 0 is v = 0, texel centres at (k + 0.5) / T): the face each
        texel centre lies in, (T, T) int32, and its barycentric weights, (T, T, 3) float32."""
        c = (np.arange(T) + 0.5) / T
        face = np.zeros((T, T), np.int32)
        bary = np.zeros((T, T, 3), np.float32)
        strip = np.clip(np.searchsorted(self.row_v, c, side="right") - 1, 0, len(self.row_v) - 2)
        uvf = self.uv[self.faces]                                     # (F, 3, 2)
        for r in range(T):
            k = strip[r]
            v0, v1 = self.row_v[k], self.row_v[k + 1]
            lam = (c[r] - v0) / (v1 - v0)
            ra, rb = self.strip_rungs[k]
            ua = self.uv[self.row_start[k]:self.row_start[k + 1], 0]
            ub = self.uv[self.row_start[k + 1]:self.row_start[k + 2], 0]
            rung_u = (1.0 - lam) * ua[ra] + lam * ub[rb]
            t = np.clip(np.searchsorted(rung_u, c, side="right") - 1, 0, len(ra) - 2)
            fi = self.strip_face_start[k] + t
            face[r] = fi
            bary[r] = _barycentric(uvf[fi], np.stack([c, np.full(T, c[r])], 1))
        return face, bary


def _barycentric(tri: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Barycentric weights (N, 3) of points p (N, 2) in triangles tri (N, 3, 2), clipped to the
    triangle (a texel centre on an edge gets weights >= 0 summing to 1)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    d00 = np.einsum("ij,ij->i", v0, v0)
    d01 = np.einsum("ij,ij->i", v0, v1)
    d11 = np.einsum("ij,ij->i", v1, v1)
    d20 = np.einsum("ij,ij->i", v2, v0)
    d21 = np.einsum("ij,ij->i", v2, v1)
    den = d00 * d11 - d01 * d01
    den = np.where(np.abs(den) < 1e-300, 1.0, den)
    wb = (d11 * d20 - d01 * d21) / den
    wc = (d00 * d21 - d01 * d20) / den
    w = np.stack([1.0 - wb - wc, wb, wc], 1)
    w = np.clip(w, 0.0, None)
    return w / np.maximum(w.sum(1, keepdims=True), 1e-300)


def sample_vertices(values: np.ndarray, faces: np.ndarray, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Barycentric interpolation of per-vertex values (V, C) at texels -> (T, T, C) float32."""
    f = faces[face]                                                  # (T, T, 3)
    vals = np.asarray(values, np.float32)
    out = vals[f[..., 0]] * bary[..., 0:1]
    out += vals[f[..., 1]] * bary[..., 1:2]
    out += vals[f[..., 2]] * bary[..., 2:3]
    return out
