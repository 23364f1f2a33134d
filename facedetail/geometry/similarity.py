"""The least-squares similarity between two point sets (Umeyama 1991), and rigid motions
(Kabsch): weighted, and robust to the points that moved on their own."""

from __future__ import annotations

import numpy as np


def _rotation(cov: np.ndarray):
    """The rotation R that best maps a to b given cov = Σ b aᵀ (3, 3), and the singular values
    with the reflection's sign applied (for the scale): (R (3, 3), signed (3,))."""
    U, S, Vt = np.linalg.svd(cov)
    d = np.array([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ np.diag(d) @ Vt, S * d


def similarity(src: np.ndarray, dst: np.ndarray):
    """(s, R, t) with dst ≈ s R src + t in the least-squares sense: src, dst (N, 3) -> s float,
    R (3, 3) a rotation, t (3,)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    R, signed = _rotation(b.T @ a / len(src))
    s = signed.sum() / max(np.mean(np.sum(a * a, axis=1)), 1e-12)
    return s, R, mu_d - s * R @ mu_s


def rigid(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None):
    """(R, t) with dst ≈ R src + t, weighted least squares (Kabsch): src, dst (N, 3),
    weights (N,) >= 0 or None (all 1) -> R (3, 3) a rotation, t (3,)."""
    w = np.ones(len(src)) if weights is None else np.asarray(weights, np.float64)
    w = w / w.sum()
    mu_s, mu_d = w @ src, w @ dst
    R, _ = _rotation(((dst - mu_d) * w[:, None]).T @ (src - mu_s))
    return R, mu_d - R @ mu_s


def robust_rigid(src: np.ndarray, dst: np.ndarray, scale_mm: float = 2.0, rounds: int = 10):
    """The rigid motion (R, t) of the points that moved together, dst ≈ R src + t: rigid()
    reweighted by Cauchy weights 1 / (1 + (r / scale_mm)²) of the residuals r, ``rounds``
    times, so that the few points that moved on their own (a dropped jaw's markers) count for
    little; then fitted again to the points within 3 scale_mm alone (where at least 3 are), so
    that those count for nothing. src, dst (N, 3) mm, N >= 3."""
    w = np.ones(len(src))
    for _ in range(rounds):
        R, t = rigid(src, dst, w)
        r = np.linalg.norm(src @ R.T + t - dst, axis=1)
        w = 1.0 / (1.0 + (r / scale_mm) ** 2)
    inliers = r < 3.0 * scale_mm
    return rigid(src, dst, inliers.astype(float)) if inliers.sum() >= 3 else (R, t)
