"""What the UV NDM would score if the coarse head put each skin point where it truly is in UV.

A method's coarse head (the generic head's topology and UV layout) is placed on the skin by the
RBF on the markers (thesis 4.3); the stereo fit moves it along its normals only (dense_fit.py).
So between the markers the head's texel (i, j) can sit on a skin point that is not the true
mesh's (i, j): the skin slid there and the markers did not see it. That *tangential* placement
error moves every recovered wrinkle in UV, away from the true NDM's.

``placement`` measures it against the truth: for each texel the true (smooth) mesh's point at
that UV, its distance from the coarse head's point at the same UV along the tangent plane, and
the flow that resamples the head's UV maps so that each texel shows its own skin point
(``realign``). Validation alone uses it (benchmarks/ndm_alignment.py): it reads the truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from facedetail.acquisition.dense_alignment import warp_by_flow
from facedetail.geometry.vectors import unit


@dataclass
class Placement:
    """tangential_mm (T, T) the coarse head's distance from the true point of each texel along
    the true surface; normal_mm (T, T) the signed distance along the true normal; flow (T, T, 2)
    (dx, dy) texels: the head's maps sampled at (j + dx, i + dy) show texel (i, j)'s true skin
    point; valid (T, T) bool where all three are defined."""

    tangential_mm: np.ndarray
    normal_mm: np.ndarray
    flow: np.ndarray
    valid: np.ndarray


def placement(head_pos: np.ndarray, head_valid: np.ndarray, true_pos: np.ndarray,
              true_normal: np.ndarray, true_valid: np.ndarray, *, refine: int = 2) -> Placement:
    """head_pos, true_pos (T, T, 3) mm: the coarse head's and the true mesh's point at each
    texel (surface_maps.uv_attribute); head_valid, true_valid (T, T) bool; true_normal
    (T, T, 3) unit. The flow finds, for each true point, the head's texel nearest to it, then
    refines it by Gauss-Newton on the head's texel Jacobian (``refine`` steps, each at most
    1.5 texels), so it is sub-texel where the head is smooth."""
    T = head_pos.shape[0]
    d = head_pos - true_pos
    dn = np.sum(d * true_normal, axis=-1)
    tang = np.linalg.norm(d - dn[..., None] * true_normal, axis=-1)
    ii, jj = np.nonzero(head_valid)
    ti, tj = np.nonzero(true_valid)
    q = true_pos[ti, tj]
    _, k = cKDTree(head_pos[ii, jj]).query(q)
    si, sj = ii[k].astype(np.float64), jj[k].astype(np.float64)
    for _ in range(refine):
        i0 = np.clip(np.round(si).astype(int), 1, T - 2)
        j0 = np.clip(np.round(sj).astype(int), 1, T - 2)
        J = np.stack([(head_pos[i0, j0 + 1] - head_pos[i0, j0 - 1]) / 2,     # d/dcol
                      (head_pos[i0 + 1, j0] - head_pos[i0 - 1, j0]) / 2], -1)  # d/drow
        JtJ = np.einsum("nka,nkb->nab", J, J) + 1e-9 * np.eye(2)
        step = np.linalg.solve(JtJ, np.einsum("nka,nk->na", J, q - head_pos[i0, j0])[..., None])
        step = np.clip(step[..., 0], -1.5, 1.5)
        sj, si = j0 + step[:, 0], i0 + step[:, 1]
    flow = np.zeros((T, T, 2), np.float32)
    flow[ti, tj, 0] = sj - tj
    flow[ti, tj, 1] = si - ti
    valid = np.zeros((T, T), bool)
    valid[ti, tj] = True
    valid &= head_valid
    return Placement(np.where(valid, tang, np.nan), np.where(valid, dn, np.nan), flow, valid)


def realign(normals: np.ndarray, valid: np.ndarray, where: Placement):
    """A method's UV normals (T, T, 3) and their valid mask resampled by ``where.flow``: each
    texel then holds the recovered normal of its own true skin point. Returns ((T, T, 3) unit,
    (T, T) bool)."""
    n, ok = warp_by_flow(normals, valid, where.flow)
    return unit(n), ok & where.valid
