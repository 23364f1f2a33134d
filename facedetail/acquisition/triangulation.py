"""Linear triangulation of markers seen by several calibrated cameras (thesis Sec. 3.1).

Each view v with projection matrix ``P_v`` (3, 4) and pixel ``p_v = (x, y, 1)`` gives
``[p_v]x P_v X = 0``; the rows of all views are stacked and solved for the homogeneous point X
by linear least squares (the right singular vector of the smallest singular value). With every
P scaled to a unit third row this is the same minimiser as ``cv2.triangulatePoints`` for two
views, and it takes any number of views.

Pixels are OpenCV pixel coordinates (the centre of the top-left pixel is (0, 0)); points are in
the world frame, mm.

A point is *degenerate* when the views do not fix it: identical cameras, a point on the baseline
(its rays coincide), rays too nearly parallel (small parallax), or a solution at infinity or
behind a camera. :func:`triangulate` flags those in ``valid``; :func:`triangulate_linear` raises.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from facedetail.errors import InputError


@dataclass(frozen=True)
class Triangulation:
    """Result of :func:`triangulate`.

    points : (N, 3) float64 mm, NaN where not ``valid``; valid : (N,) bool;
    reason : tuple of N strings, "" for a valid point, else why it was rejected;
    parallax_deg : (N,) float64, the largest angle between two observing rays.
    """

    points: np.ndarray
    valid: np.ndarray
    reason: tuple
    parallax_deg: np.ndarray


def _check(P, pixels, observed):
    P = np.asarray(P, np.float64)
    pixels = np.asarray(pixels, np.float64)
    if P.ndim != 3 or P.shape[1:] != (3, 4):
        raise InputError(None, "P", f"expected (V, 3, 4) projection matrices, got shape {P.shape}")
    V = P.shape[0]
    if V < 2:
        raise InputError(None, "P", f"triangulation needs at least 2 views, got {V}")
    if pixels.ndim != 3 or pixels.shape[0] != V or pixels.shape[2] != 2:
        raise InputError(None, "pixels", f"expected (V={V}, N, 2) pixel coordinates, "
                                         f"got shape {pixels.shape}")
    if not np.all(np.isfinite(P)):
        raise InputError(None, "P", "projection matrices contain NaN or infinity")
    if observed is None:
        observed = np.ones(pixels.shape[:2], bool)
    observed = np.asarray(observed, bool)
    if observed.shape != pixels.shape[:2]:
        raise InputError(None, "observed", f"expected (V, N) = {pixels.shape[:2]} booleans, "
                                           f"got shape {observed.shape}")
    bad = observed & ~np.all(np.isfinite(pixels), axis=2)
    if bad.any():
        v, n = np.argwhere(bad)[0]
        raise InputError(None, "pixels", f"pixel of point {n} in view {v} is NaN/infinite but "
                                         f"marked observed")
    return P, pixels, observed


def _camera_centres(P: np.ndarray) -> np.ndarray:
    """Homogeneous camera centres (V, 4): the null vectors of each P."""
    return np.linalg.svd(P)[2][:, -1, :]


def triangulate(P, pixels, *, observed=None, min_parallax_deg: float = 1.0,
                rank_tol: float = 1e-9) -> Triangulation:
    """Triangulate N points from V >= 2 views, flagging degenerate ones.

    P : (V, 3, 4) float64 projection matrices K [R | t] (world mm -> pixels);
    pixels : (V, N, 2) float64 OpenCV pixel coordinates;
    observed : (V, N) bool or None (all), views that saw each point; unobserved pixels are ignored;
    min_parallax_deg : a point whose observing rays all lie within this angle is rejected;
    rank_tol : rejected when the second-smallest singular value of the stacked system
        is below ``rank_tol`` times the largest (the system does not fix a single point).
    """
    P, pixels, observed = _check(P, pixels, observed)
    V, N = pixels.shape[:2]
    x = np.where(observed, pixels[..., 0], 0.0)
    y = np.where(observed, pixels[..., 1], 0.0)
    # Scale each P so that its third row gives the depth: the algebraic residual of a view is
    # then depth times its pixel error, whatever scale P was given in.
    Pn = P / np.linalg.norm(P[:, 2, :3], axis=1)[:, None, None]
    P0, P1, P2 = (Pn[:, None, k, :] for k in range(3))       # (V, 1, 4)
    # [p]x P X = 0 (thesis Sec. 3.1), written in pixel coordinates translated so that p is the
    # origin: [(0, 0, 1)]x (T P) has the rows -(P1 - y P2), (P0 - x P2) and 0. (The untranslated
    # third row, x P1 - y P0, weights the error by the pixel's distance from the image origin.)
    rows = np.stack([P0 - x[..., None] * P2, P1 - y[..., None] * P2], axis=2)  # (V, N, 2, 4)
    rows = rows * observed[..., None, None]
    A = rows.transpose(1, 0, 2, 3).reshape(N, 2 * V, 4)
    _, s, vt = np.linalg.svd(A)
    Xh = vt[:, -1, :]                                         # (N, 4)

    reason = [""] * N
    n_obs = observed.sum(axis=0)
    rank_bad = s[:, 2] <= rank_tol * s[:, 0]
    at_inf = np.abs(Xh[:, 3]) <= 1e-12 * np.linalg.norm(Xh[:, :3], axis=1)
    X = Xh[:, :3] / np.where(at_inf, 1.0, Xh[:, 3])[:, None]

    # Depth of X in each camera (positive in front): sign(det M) * w / |m3|, with w = (P X)_3.
    M = P[:, :, :3]
    w = np.einsum("vk,nk->vn", P[:, 2, :3], X) + P[:, 2, 3][:, None]
    depth = np.sign(np.linalg.det(M))[:, None] * w / np.linalg.norm(P[:, 2, :3], axis=1)[:, None]
    behind = np.any(observed & (depth <= 0), axis=0)

    # Parallax: the largest angle between the rays from the observing cameras to X.
    C = _camera_centres(P)
    C = C[:, :3] / np.where(np.abs(C[:, 3:]) > 1e-300, C[:, 3:], 1e-300)
    rays = X[None, :, :] - C[:, None, :]                      # (V, N, 3)
    rays /= np.maximum(np.linalg.norm(rays, axis=2, keepdims=True), 1e-300)
    cos = np.einsum("vnk,unk->nvu", rays, rays)
    both = observed.T[:, :, None] & observed.T[:, None, :]
    angle = np.degrees(np.arccos(np.clip(np.where(both, cos, 1.0), -1.0, 1.0)))
    parallax = angle.max(axis=(1, 2))

    for n in range(N):
        if n_obs[n] < 2:
            reason[n] = f"seen in {n_obs[n]} view(s), needs 2"
        elif rank_bad[n]:
            reason[n] = ("the views do not fix a single point (identical cameras or point on "
                         "the baseline)")
        elif at_inf[n]:
            reason[n] = "solution at infinity (parallel rays)"
        elif parallax[n] < min_parallax_deg:
            reason[n] = f"parallax {parallax[n]:.3g} deg < {min_parallax_deg} deg"
        elif behind[n]:
            reason[n] = "solution behind a camera"
    valid = np.array([r == "" for r in reason], bool)
    X = np.where(valid[:, None], X, np.nan)
    return Triangulation(X, valid, tuple(reason), parallax)


def triangulate_linear(P, pixels, **kw) -> np.ndarray:
    """Linear least-squares triangulation of ``[p]x M P = 0`` over all views (thesis Sec. 3.1).

    P : (V, 3, 4) float64, V >= 2; pixels : (V, N, 2) float64 -> points (N, 3) float64 mm.
    Keyword arguments go to :func:`triangulate`. Raises InputError naming the first degenerate
    point; use :func:`triangulate` to get a ``valid`` mask instead.
    """
    t = triangulate(P, pixels, **kw)
    if not t.valid.all():
        bad = np.flatnonzero(~t.valid)
        raise InputError(None, "pixels", f"{len(bad)} point(s) cannot be triangulated, first "
                                         f"point {bad[0]}: {t.reason[bad[0]]}")
    return t.points


def reprojection_residuals(P, pixels, X) -> np.ndarray:
    """Pixel distance between each observation and the projection of its point.

    P : (V, 3, 4) float64; pixels : (V, N, 2) float64; X : (N, 3) float64 mm -> (V, N) float64 px.
    """
    P = np.asarray(P, np.float64)
    pixels = np.asarray(pixels, np.float64)
    X = np.asarray(X, np.float64)
    if X.ndim != 2 or X.shape[1] != 3 or pixels.ndim != 3 or pixels.shape[1] != X.shape[0] \
            or P.ndim != 3 or P.shape[1:] != (3, 4) or P.shape[0] != pixels.shape[0]:
        raise InputError(None, "X", f"expected P (V, 3, 4), pixels (V, N, 2), X (N, 3); got "
                                    f"{P.shape}, {pixels.shape}, {X.shape}")
    proj = np.einsum("vij,nj->vni", P[:, :, :3], X) + P[:, None, :, 3]
    uv = proj[..., :2] / proj[..., 2:3]
    return np.linalg.norm(uv - pixels, axis=2)
