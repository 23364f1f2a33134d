"""The generic head fitted to dense stereo points: a Laplacian-regularised, robust
point-to-plane deformation that keeps its topology and UV layout (not in the thesis, which stops
at the RBF on the markers, 4.3; issue #15 of the project).

Unknowns are the vertices' offsets t (V,) along the RBF head's normals n₀: x = x₀ + t n₀, so
the fit changes the shape, never the parameterisation (no vertex slides across the UV layout).
Each stereo point p_k, seen through center pixel k,
is compared with the point of the current mesh on the same pixel's ray: s_k = Σ_j b_kj x_j over
its triangle's vertices with barycentric weights b_kj. The energy

    E(t) = Σ_k w_k (n_k · (s_k − p_k))² + λ ‖L t‖² + μ ‖t‖²

keeps the offsets smooth (L: the mesh's uniform graph Laplacian) and measures each point along
its triangle's normal n_k (point-to-plane), so a stereo point need not lie under a vertex. w_k are Cauchy weights of the last residuals (IRLS), so stereo outliers
count for little. Each round rasterises the current mesh again (new triangles and weights
per pixel) and solves the sparse normal equations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from facedetail.formats.mesh_io import vertex_normals
from facedetail.geometry.cameras import Camera
from facedetail.geometry.raster import rasterize


@dataclass
class DenseFit:
    """vertices (V, 3) mm the fitted head; residual_mm (N,) the stereo points' signed
    point-to-plane distances to it (on the last round's triangles); used (N,) bool which stereo
    points lay on the mesh."""

    vertices: np.ndarray
    residual_mm: np.ndarray
    used: np.ndarray

    def stats(self) -> dict:
        """Distances (mm) of the stereo points to the fitted head: mean, median, p90."""
        r = np.abs(self.residual_mm[self.used])
        if not len(r):
            return {"mean": None, "median": None, "p90": None, "points": 0}
        return {"mean": float(r.mean()), "median": float(np.median(r)),
                "p90": float(np.percentile(r, 90)), "points": int(len(r))}


def graph_laplacian(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """Uniform graph Laplacian (n, n) of a triangle mesh: L x = x_i − mean of its neighbours."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    A = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                      shape=(n, n)).tocsr()
    deg = np.asarray(A.sum(axis=1)).ravel()
    inv = sp.diags(1.0 / np.maximum(deg, 1))
    return (sp.identity(n) - inv @ A).tocsr()


@dataclass
class DepthView:
    """One depth map to fit: cam the Camera, depth (H, W) z mm, valid (H, W) bool, weight
    (H, W) confidence or None (1)."""

    cam: Camera
    depth: np.ndarray
    valid: np.ndarray
    weight: np.ndarray | None = None


def fit_to_depth(vertices: np.ndarray, faces: np.ndarray, cam: Camera, depth: np.ndarray,
                 valid: np.ndarray, *, weight: np.ndarray | None = None, **kw) -> DenseFit:
    """fit_to_depths with one depth map."""
    return fit_to_depths(vertices, faces, [DepthView(cam, depth, valid, weight)], **kw)


def fit_to_depths(vertices: np.ndarray, faces: np.ndarray, views: list, *,
                  smoothness: float = 30.0, anchor: float = 1e-3, scale_mm: float = 0.3,
                  rounds: int = 3, stride: int = 2) -> DenseFit:
    """Fit a mesh to depth maps of one or more cameras (the module docstring's energy, its
    data term summed over them).

    vertices : (V, 3) mm the start and prior x₀ (the RBF head); faces : (F, 3); views : the
    DepthView of each camera; smoothness : λ; anchor : μ; scale_mm : the Cauchy scale of the
    residuals; rounds : IRLS rounds (each rasterises again); stride : use every stride-th
    pixel in x and y. Returns the DenseFit (its residuals: the views' points in order).
    """
    x0 = np.asarray(vertices, np.float64)
    V = len(x0)
    n0 = vertex_normals(x0, faces)
    data = []
    for dv in views:
        H, W = dv.depth.shape
        sel = np.zeros((H, W), bool)
        sel[::stride, ::stride] = True
        sel &= dv.valid
        ys, xs = np.nonzero(sel)
        pts = dv.cam.backproject(np.stack([xs, ys], 1).astype(np.float64), dv.depth[ys, xs])
        w = np.ones(len(ys)) if dv.weight is None else np.asarray(dv.weight, np.float64)[ys, xs]
        data.append((dv.cam, ys, xs, pts, w))
    L = graph_laplacian(faces, V)
    R = (smoothness * (L.T @ L) + anchor * sp.identity(V)).tocsr()
    t = np.zeros(V)
    x = x0.copy()
    last = None
    for it in range(rounds):
        rows = [_rows(x, x0, n0, faces, cam, ys, xs, pts, stride)
                for cam, ys, xs, pts, _ in data]
        A = sp.vstack([r[0] for r in rows]).tocsr()
        const = np.concatenate([r[1] for r in rows])
        wk = np.concatenate([w[r[2]] for (_, _, _, _, w), r in zip(data, rows)])
        if last is not None:
            wk = wk / (1.0 + ((A @ last + const) / scale_mm) ** 2)   # IRLS (Cauchy)
        M = (A.T @ A.multiply(wk[:, None]).tocsr() + R).tocsc()
        # symmetric positive definite: SuperLU in symmetric mode with a minimum-degree
        # ordering of Mᵀ + M is ~3× faster here than spsolve's default (COLAMD)
        t = splu(M, permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True}).solve(
            -(A.T @ (wk * const)))
        last = t
        x = x0 + n0 * t[:, None]
    # the final residuals: point-to-plane on the last round's triangles (no new raster)
    final = A @ t + const
    resid, used, at = [], [], 0
    for (cam, ys, xs, pts, _), (_, _, k) in zip(data, rows):
        r = np.zeros(len(ys))
        r[k] = final[at:at + len(k)]
        at += len(k)
        u = np.zeros(len(ys), bool)
        u[k] = True
        resid.append(r)
        used.append(u)
    return DenseFit(x, np.concatenate(resid), np.concatenate(used))


def _rows(x, x0, n0, faces, cam, ys, xs, pts, stride=1):
    """One camera's data rows at the current mesh x: (A (n, V), const (n,), which points (n,)),
    residual_k(t) = Σ_j b_kj (n_k · n0_j) t_j + n_k · (Σ_j b_kj x0_j − p_k)."""
    if not len(ys):
        return sp.csr_matrix((0, len(x0))), np.zeros(0), np.zeros(0, np.int64)
    xy = cam.project(x)
    # only triangles whose box meets the points' box can cover a point: the others are left
    # out of the raster (the points' triangles and weights are the same without them)
    box_lo, box_hi = np.array([xs.min(), ys.min()]) - 1, np.array([xs.max(), ys.max()]) + 1
    tri_xy = xy[faces]
    near = np.flatnonzero(np.all(tri_xy.max(1) >= box_lo, 1) & np.all(tri_xy.min(1) <= box_hi, 1))
    # the points lie on every stride-th pixel: the raster of the image scaled by 1/stride has
    # its pixel centres exactly there (and a power-of-two stride changes no rounding)
    fid, bary = rasterize(xy / stride, cam.depth(x), faces[near], -(-cam.width // stride),
                          -(-cam.height // stride), perspective=True)
    fid = np.where(fid >= 0, near[np.maximum(fid, 0)], -1)
    ys, xs = ys // stride, xs // stride
    f = fid[ys, xs]
    k = np.flatnonzero(f >= 0)
    tri = faces[f[k]]                                         # (n, 3)
    b = bary[ys[k], xs[k]].astype(np.float64)                 # (n, 3)
    a, bb, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    nrm = np.cross(bb - a, c - a)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    coef = b * np.einsum("ic,ijc->ij", nrm, n0[tri])          # (n, 3)
    const = np.einsum("ic,ic->i", nrm, (b[:, :, None] * x0[tri]).sum(1) - pts[k])
    A = sp.csr_matrix((coef.ravel(), (np.repeat(np.arange(len(k)), 3), tri.ravel())),
                      shape=(len(k), len(x0)))
    return A, const, k
