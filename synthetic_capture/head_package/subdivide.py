"""Scan density for an imported mesh: split edges until they meet the procedural head's rule.

The rule is the procedural head's (synthetic_capture.head.layout.edge_target, the resolution's
face target over the face region, coarser elsewhere): an edge is split at its midpoint while it
is longer than the target of either end in any reference pose (every expression the package
renders). Faces with one, two or three split edges become two, three or four (conforming, the
orientation kept), as in synthetic_capture.head.mesh.refine. New vertices keep the imported
UVs (their UV is the midpoint of the edge's), so the imported texture and displacement maps
apply unchanged; both copies of an edge on a UV seam get one welded point.

Positions of new vertices are curved, not flat: a Phong-tessellation midpoint (the midpoint
pulled half-way to its projections on the two ends' tangent planes, ALPHA) with the normal the
normalised mean of the ends' normals, so a coarse scan-fitted template does not shade as facets.
The same rounds are replayed for every expression (Subdivision.apply), so all share topology.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..head.mesh import UVMesh, edges_of

ALPHA = 0.5      # a sphere's midpoint to second order (3/4, the usual choice, bulges)


def _rotate(a: np.ndarray, r: np.ndarray) -> np.ndarray:
    idx = (np.arange(3)[None, :] + r[:, None]) % 3
    return np.take_along_axis(a, idx, axis=1)


def _split_faces(faces: np.ndarray, mid: np.ndarray, fe: np.ndarray, diag) -> np.ndarray:
    """One refinement step's faces; mid (E,) the new vertex of each split edge or -1; fe
    (F, 3) the edges of each face; diag(a, p, q, c) True where p-c is the shorter diagonal."""
    m = mid[fe]
    k = (m >= 0).sum(1)
    out = [faces[k == 0]]
    f1, m1 = faces[k == 1], m[k == 1]
    r = np.argmax(m1 >= 0, axis=1)
    f1, m1 = _rotate(f1, r), _rotate(m1, r)
    out += [np.stack([f1[:, 0], m1[:, 0], f1[:, 2]], 1), np.stack([m1[:, 0], f1[:, 1], f1[:, 2]], 1)]
    f2, m2 = faces[k == 2], m[k == 2]
    r = (np.argmax(m2 < 0, axis=1) + 1) % 3
    f2, m2 = _rotate(f2, r), _rotate(m2, r)
    a, b, c, p, q = f2[:, 0], f2[:, 1], f2[:, 2], m2[:, 0], m2[:, 1]
    out.append(np.stack([p, b, q], 1))
    qs = diag(a, p, q, c)
    out.append(np.where(qs[:, None], np.stack([a, p, c], 1), np.stack([a, p, q], 1)))
    out.append(np.where(qs[:, None], np.stack([p, q, c], 1), np.stack([a, q, c], 1)))
    f3, m3 = faces[k == 3], m[k == 3]
    a, b, c, p, q, s = f3[:, 0], f3[:, 1], f3[:, 2], m3[:, 0], m3[:, 1], m3[:, 2]
    out += [np.stack([a, p, s], 1), np.stack([p, b, q], 1), np.stack([s, q, c], 1),
            np.stack([p, q, s], 1)]
    return np.concatenate(out), np.concatenate(
        [np.zeros(len(out[0]), bool)] + [np.ones(len(o), bool) for o in out[1:]])


def phong_midpoints(P, N, a, b) -> tuple[np.ndarray, np.ndarray]:
    """Curved midpoints (E, 3) of edges a-b (index arrays) and their unit normals."""
    pa, pb, na, nb = P[a], P[b], N[a], N[b]
    m = 0.5 * (pa + pb)
    ta = m - np.einsum("ij,ij->i", m - pa, na)[:, None] * na
    tb = m - np.einsum("ij,ij->i", m - pb, nb)[:, None] * nb
    n = na + nb
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return (1.0 - ALPHA) * m + ALPHA * 0.5 * (ta + tb), n


@dataclass
class Subdivision:
    """The refined mesh: uv (V, 2), faces (F, 3), weld (V,) (the first V0 vertices are the
    coarse ones, in order); ``rounds``: per round, the parent edges (E_k, 2) of its new
    vertices, appended in that order."""

    coarse: UVMesh
    uv: np.ndarray
    faces: np.ndarray
    weld: np.ndarray
    rounds: list = field(default_factory=list)

    @property
    def n_new(self) -> int:
        return int(sum(len(r) for r in self.rounds))

    def apply(self, P: np.ndarray) -> np.ndarray:
        """Positions (V, 3) of the refined mesh for coarse positions P (V0, 3)."""
        if not self.rounds:
            return np.asarray(P, np.float64)
        N = self.coarse.vertex_normals(np.asarray(P, np.float64))
        P = np.asarray(P, np.float64)
        for ab in self.rounds:
            m, n = phong_midpoints(P, N, ab[:, 0], ab[:, 1])
            P, N = np.concatenate([P, m]), np.concatenate([N, n])
        return P


def subdivide(coarse: UVMesh, poses: list, targets, rounds: int = 12) -> Subdivision:
    """Refine ``coarse`` until no edge is longer than ``targets`` of its ends in any of
    ``poses`` (list of (V0, 3) mm; the first the neutral). ``targets(uv, P_neutral, lo)``: edge
    targets (mm) of the vertices from index lo on, given the refined mesh's uv and neutral
    positions so far ((V, 2), (V, 3))."""
    uv, faces, weld = coarse.uv.copy(), coarse.faces.copy(), coarse.weld.copy()
    Ps = [np.asarray(p, np.float64) for p in poses]
    Ns = [coarse.vertex_normals(p) for p in Ps]
    tgt = targets(uv, Ps[0], 0)
    fresh = np.ones(len(faces), bool)
    done = []
    for _ in range(rounds):
        edges, fe = edges_of(faces)
        check = np.zeros(len(edges), bool)
        check[fe[fresh].ravel()] = True
        ci = np.flatnonzero(check)
        a, b = edges[ci, 0], edges[ci, 1]
        limit = np.minimum(tgt[a], tgt[b])
        longest = np.max([np.linalg.norm(P[a] - P[b], axis=1) for P in Ps], axis=0)
        split = np.zeros(len(edges), bool)
        split[ci] = longest > limit
        if not split.any():
            break
        ab = edges[split]
        V = len(uv)
        mid = np.full(len(edges), -1, np.int64)
        mid[split] = V + np.arange(len(ab))
        # a seam's two copies of one edge: one point (weld to the first copy)
        key = np.sort(weld[ab], axis=1)
        _, first, inv = np.unique(key[:, 0] * (len(weld) + 1) + key[:, 1], return_index=True,
                                  return_inverse=True)
        new_weld = V + first[inv.ravel()]
        uv = np.concatenate([uv, 0.5 * (uv[ab[:, 0]] + uv[ab[:, 1]])])
        weld = np.concatenate([weld, new_weld])
        for k in range(len(Ps)):
            m, n = phong_midpoints(Ps[k], Ns[k], ab[:, 0], ab[:, 1])
            Ps[k], Ns[k] = np.concatenate([Ps[k], m]), np.concatenate([Ns[k], n])
        tgt = np.concatenate([tgt, targets(uv, Ps[0], V)])
        def diag(a_, p, q, c, P0=Ps[0]):
            return np.linalg.norm(P0[p] - P0[c], axis=1) < np.linalg.norm(P0[a_] - P0[q], axis=1)
        faces, fresh = _split_faces(faces, mid, fe, diag)
        done.append(ab)
    return Subdivision(coarse, uv, faces, weld, done)
