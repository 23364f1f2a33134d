"""Lengths and unit vectors of arrays of 3-vectors, the project's one way to normalise.

``np.linalg.norm(v, axis=-1)`` reduces along a 3-long last axis element by element; the dot
product through ``einsum`` gives the same lengths (to the last bit or one ulp) about 3x faster
on the million-vector maps of the scoring and the reconstruction.
"""

from __future__ import annotations

import numpy as np


def lengths(v: np.ndarray) -> np.ndarray:
    """Euclidean lengths of the last axis. v : (..., C) float -> (...) of v's float type."""
    v = np.asarray(v)
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def unit(v: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """v (..., C) divided by its lengths, floored at ``eps`` (a zero vector stays zero)."""
    v = np.asarray(v)
    return v / np.maximum(lengths(v), eps)[..., None]
