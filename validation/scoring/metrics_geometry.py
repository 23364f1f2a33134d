"""Geometric errors in millimetres: 3D points (markers), reprojection in pixels, mesh to surface.

Point-to-surface distance is exact (closest point on each candidate triangle, via
``trimesh.triangles.closest_point``); candidate triangles come from a KD-tree on triangle
centroids with a bound that cannot miss the nearest one (see ``point_to_mesh_distance_mm``).
``trimesh.proximity`` would need the optional ``rtree`` package, which is not a dependency.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from facedetail.errors import InputError
from facedetail.geometry.cameras import Camera
from validation.scoring.metrics_stats import summary_stats


def _points(a, field: str, n: int | None = None, dims: int = 3) -> np.ndarray:
    p = np.asarray(a, np.float64)
    if p.ndim != 2 or p.shape[1] != dims or (n is not None and len(p) != n):
        want = f"({n if n is not None else 'N'}, {dims})"
        raise InputError(None, field, f"expected {want} numbers, got shape {p.shape}")
    return p


def _found(found, n: int, field: str = "found") -> np.ndarray:
    if found is None:
        return np.ones(n, bool)
    f = np.asarray(found)
    if f.dtype != bool or f.shape != (n,):
        raise InputError(None, field, f"expected a bool array of shape ({n},), "
                                      f"got {f.dtype} {f.shape}")
    return f


def point_errors_mm(est: np.ndarray, true: np.ndarray, found: np.ndarray | None = None) -> dict:
    """Euclidean error of estimated 3D points (e.g. triangulated markers), in mm.

    est, true : (N, 3) float64 mm; found : (N,) bool, the points the method recovered (rows of
    ``est`` outside it may hold anything, NaN included). Returns {"rms", "max", "mean", "median",
    "count", "missing"}: count = found points scored, missing = N - count. No found point ->
    {"count": 0, "missing": N}.
    """
    t = _points(true, "true")
    e = _points(est, "est", len(t))
    f = _found(found, len(t))
    d = np.linalg.norm(e[f] - t[f], axis=1) if f.any() else np.zeros(0)
    out = summary_stats(d, ("mean", "median", "rms", "max"), field="est")
    out["missing"] = int(len(t) - f.sum())
    return out


def reprojection_stats(camera: Camera, points_mm: np.ndarray, observed_px: np.ndarray,
                       found: np.ndarray | None = None) -> dict:
    """Pixel distance between 3D points projected by ``camera`` and their observed 2D positions.

    points_mm : (N, 3) float64 world mm; observed_px : (N, 2) float64 OpenCV pixel coordinates;
    found : (N,) bool, the points observed in this view. Returns {"mean", "median", "rms", "max",
    "count"} in pixels. Points behind the camera (z <= 0) cannot be projected: InputError.
    """
    p = _points(points_mm, "points_mm")
    o = _points(observed_px, "observed_px", len(p), dims=2)
    f = _found(found, len(p))
    if f.any() and (camera.depth(p[f]) <= 0).any():
        raise InputError(None, "points_mm", "points behind the camera cannot be reprojected")
    d = np.linalg.norm(camera.project(p[f]) - o[f], axis=1) if f.any() else np.zeros(0)
    return summary_stats(d, ("mean", "median", "rms", "max"), field="observed_px")


class SurfaceDistance:
    """Exact unsigned distances from points to one triangle mesh's surface, for many queries.

    vertices : (V, 3) float64 mm; faces : (F, 3) int. Triangles are grouped by their radius r
    (largest centroid-to-vertex distance), in doubling bins above the median, each group with a KD-tree on its
    centroids: a triangle of radius <= R whose centroid is farther than u + R from a point is
    farther than u from it. u is an upper bound (the exact distance to the best of the nearest
    (3) centroids of every group), then every group's triangles within u + R are tested exactly.
    Grouping keeps a scan-dense face from being searched with the radius of the coarse crown.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        v = _points(vertices, "vertices")
        f = np.asarray(faces)
        if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or not np.issubdtype(f.dtype, np.integer):
            raise InputError(None, "faces", f"expected (F, 3) integers with F > 0, got {f.dtype} {f.shape}")
        if f.min() < 0 or f.max() >= len(v):
            raise InputError(None, "faces", f"vertex index out of range 0..{len(v) - 1}")
        self.tri = v[f]                                        # (F, 3, 3)
        centroid = (self.tri[:, 0] + self.tri[:, 1] + self.tri[:, 2]) / 3.0
        d = self.tri - centroid[:, None]
        radius = np.sqrt(np.einsum("fvk,fvk->fv", d, d).max(axis=1))  # 7x faster than norm
        # bins: up to the median radius (the scan-dense face), then doubling
        level = np.maximum(np.ceil(np.log2(np.maximum(radius, 1e-12) / np.median(radius))), 0)
        self.groups = []                                       # (R, triangle ids, tree)
        for lv in np.unique(level):
            ids = np.flatnonzero(level == lv)
            self.groups.append((float(radius[ids].max()), ids,
                                cKDTree(centroid[ids], leafsize=32, balanced_tree=False,
                                        compact_nodes=False)))

    def to(self, points: np.ndarray, chunk: int = 4096) -> np.ndarray:
        """(N,) float64 mm: the distance of each point (N, 3) to the surface."""
        p = _points(points, "points")
        out = np.empty(len(p))
        for s in range(0, len(p), chunk):
            q = p[s:s + chunk]
            u = np.full(len(q), np.inf)
            for _, ids, tree in self.groups:
                k = min(3, len(ids))
                _, near = tree.query(q, k=k)
                u = np.minimum(u, _pair_distance(self.tri, q, ids[near.reshape(len(q), k)])
                               .min(axis=1))
            best = u.copy()
            for r, ids, tree in self.groups:
                cand = tree.query_ball_point(q, u + r + 1e-9)
                lengths = np.fromiter((len(c) for c in cand), int, len(q))
                if not lengths.any():
                    continue
                rows = np.repeat(np.arange(len(q)), lengths)
                cols = ids[np.concatenate([np.asarray(c, int) for c in cand])]
                d = np.linalg.norm(trimesh.triangles.closest_point(self.tri[cols], q[rows])
                                   - q[rows], axis=1)
                np.minimum.at(best, rows, d)
            out[s:s + chunk] = best
        return out


def point_to_mesh_distance_mm(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                              chunk: int = 4096) -> np.ndarray:
    """Unsigned distance from each point to the nearest point of a triangle mesh's surface.

    points : (N, 3) float64 mm; vertices : (V, 3) float64 mm; faces : (F, 3) int.
    Returns (N,) float64 mm (exact: see SurfaceDistance).
    """
    return SurfaceDistance(vertices, faces).to(points, chunk)


def _pair_distance(tri: np.ndarray, q: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Distance from q[i] to triangle idx[i, j], (n, k)."""
    n, k = idx.shape
    rows = np.repeat(np.arange(n), k)
    cp = trimesh.triangles.closest_point(tri[idx.ravel()], q[rows])
    return np.linalg.norm(cp - q[rows], axis=1).reshape(n, k)


def mesh_distance_mm(vertices_a: np.ndarray, vertices_b, faces_b: np.ndarray | None = None,
                     mask: np.ndarray | None = None) -> dict:
    """Distance from mesh A's vertices to mesh B's surface (one-sided), summarised in mm.

    vertices_a : (V, 3) float64 mm; vertices_b : (W, 3) float64 mm and faces_b : (F, 3) int, or
    vertices_b a SurfaceDistance of mesh B (built once, queried many times) and faces_b None;
    mask : (V,) bool, the vertices of A to score (e.g. the face region). Returns {"mean", "rms",
    "p90", "max", "count"}.
    """
    a = _points(vertices_a, "vertices_a")
    m = _found(mask, len(a), "mask")
    surface = vertices_b if isinstance(vertices_b, SurfaceDistance) else \
        SurfaceDistance(vertices_b, faces_b)
    d = surface.to(a[m]) if m.any() else np.zeros(0)
    return summary_stats(d, ("mean", "rms", "p90", "max"), field="vertices_a")
