"""The generic head the method deforms for an imported subject: never the subject's own mesh.

It has the package's coarse topology and UVs (so the method's UV maps and the truth's index
the same layout, as the procedural head's generic and subject share theirs) and marker
vertices at the subject's marker vertices (the same UVs).

- ``[identities]`` (two or more neutral meshes of other people, same topology): their mean,
  each brought into the harness frame like the neutral;
- otherwise a *template* made from the subject's neutral: Taubin-smoothed (uniform Laplacian,
  lambda/mu steps, the open boundary held; SMOOTH_MM the length over which detail is removed:
  nose, lips and brow lose their individual shape), then scaled per axis and moved so that its
  landmarks best match (least squares) the harness's average head's: the size and proportions
  are the average person's, not the subject's. It is closer to the subject than a truly
  generic model would be; the coarse-geometry scores are optimistic by that much.
"""

from __future__ import annotations

import numpy as np

from facedetail.formats.mesh_io import TriMesh

from .align import target_landmarks

SMOOTH_MM = 12.0
LAMBDA, MU = 0.5, -0.53


def _neighbours(faces: np.ndarray, weld: np.ndarray, n: int):
    """Row-normalised sparse (n, n) uniform Laplacian weights over welded vertices, and the
    boundary vertices (on an edge used by one face)."""
    from scipy.sparse import coo_matrix
    f = weld[faces]
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = e[e[:, 0] != e[:, 1]]
    key = np.sort(e, axis=1)
    uniq, count = np.unique(key[:, 0] * n + key[:, 1], return_counts=True)
    a, b = uniq // n, uniq % n
    boundary = np.zeros(n, bool)
    boundary[a[count == 1]] = True
    boundary[b[count == 1]] = True
    W = coo_matrix((np.ones(2 * len(a)), (np.r_[a, b], np.r_[b, a])), shape=(n, n)).tocsr()
    deg = np.asarray(W.sum(1)).ravel()
    from scipy.sparse import diags
    return diags(1.0 / np.maximum(deg, 1.0)) @ W, boundary


def template(neutral: np.ndarray, faces: np.ndarray, weld: np.ndarray,
             lm_vertices: dict) -> tuple[np.ndarray, int]:
    """The smoothed, landmark-rescaled template (V, 3) and the number of Taubin iterations."""
    n = len(neutral)
    L, boundary = _neighbours(faces, weld, n)
    P = neutral.copy()
    edge = np.linalg.norm(neutral[faces[:, 0]] - neutral[faces[:, 1]], axis=1)
    h = float(np.median(edge[edge > 0])) if np.any(edge > 0) else 1.0
    iters = int(np.clip(np.ceil((SMOOTH_MM / h) ** 2), 4, 400))
    free = ~boundary & (weld == np.arange(n))
    for _ in range(iters):
        for f in (LAMBDA, MU):
            d = L @ P - P
            P[free] += f * d[free]
        P = P[weld]
    names = list(lm_vertices)
    src = P[[lm_vertices[k] for k in names]]
    dst = target_landmarks(names)
    out = P.copy()
    for ax in range(3):                 # per axis: dst ~ s * src + t
        A = np.stack([src[:, ax], np.ones(len(src))], 1)
        (s, t), *_ = np.linalg.lstsq(A, dst[:, ax], rcond=None)
        out[:, ax] = s * P[:, ax] + t
    return out, iters


def generic_head(neutral, identities: dict, faces, uv, weld, lm_vertices: dict):
    """(TriMesh, description): the mean of the identities if there are any, else the template."""
    if identities:
        P = np.mean([identities[k] for k in sorted(identities)], axis=0)
        how = f"mean of the package's {len(identities)} identities ({', '.join(sorted(identities))})"
    else:
        P, iters = template(neutral, faces, weld, lm_vertices)
        how = (f"template: the subject's neutral Taubin-smoothed ({iters} iterations, "
               f"~{SMOOTH_MM:g} mm), scaled per axis onto the harness's average-head landmarks")
    return TriMesh(P, faces.copy(), uv.copy()), how
