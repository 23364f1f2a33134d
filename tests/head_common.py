"""Shared helpers for the procedural-head tests (tiny heads, cached per session)."""

import os
import tempfile
from functools import lru_cache
from pathlib import Path

# keep the layout cache out of the user's home while testing (it only saves time)
os.environ.setdefault("FACEDETAIL_CACHE", str(Path(tempfile.gettempdir()) / "facedetail-test-cache"))

import numpy as np  # noqa: E402

from synthetic_capture.head import make_head  # noqa: E402


@lru_cache(maxsize=None)
def tiny_head(seed: int = 0):
    return make_head(seed, "tiny")


def bilinear(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup of a (T, T[, C]) UV map (row 0 is v = 0, texel centres at (k + 0.5) / T)."""
    T = img.shape[0]
    x = np.clip(uv[:, 0] * T - 0.5, 0, T - 1.000001)
    y = np.clip(uv[:, 1] * T - 0.5, 0, T - 1.000001)
    i, j = y.astype(int), x.astype(int)
    a, b = y - i, x - j
    if img.ndim == 3:
        a, b = a[:, None], b[:, None]
    return ((img[i, j] * (1 - b) + img[i, j + 1] * b) * (1 - a)
            + (img[i + 1, j] * (1 - b) + img[i + 1, j + 1] * b) * a)


def face_texels(head) -> np.ndarray:
    """(T, T) bool: texels in the face region (forehead to chin, ear to ear), mouth slit excluded."""
    from synthetic_capture.head import anatomy, coords
    from synthetic_capture.head.layout import face_mask
    T = head.texture_size
    u, v = coords.texel_centres(T)
    X, Y = np.meshgrid(coords.u_to_x(u), coords.v_to_y(v))
    return face_mask(X, Y) & (anatomy.MOUTH.inside_depth(X.ravel(), Y.ravel()).reshape(T, T) <= 0)
