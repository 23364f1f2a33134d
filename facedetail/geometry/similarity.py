"""The least-squares similarity between two point sets (Umeyama 1991)."""

from __future__ import annotations

import numpy as np


def similarity(src: np.ndarray, dst: np.ndarray):
    """(s, R, t) with dst ≈ s R src + t in the least-squares sense: src, dst (N, 3) -> s float,
    R (3, 3) a rotation, t (3,)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    U, S, Vt = np.linalg.svd(b.T @ a / len(src))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    s = np.trace(np.diag(S) @ D) / max(np.mean(np.sum(a * a, axis=1)), 1e-12)
    return s, R, mu_d - s * R @ mu_s
