"""Retargeting an NDM to another head (thesis Fig. 26: a female's NDM onto a male model).

Both heads share the UV layout, so the NDM's texels line up. ``retarget_world`` is the thesis's
direct transfer: the target's model normal plus the source's world-space NDM. ``retarget_tangent``
first expresses the NDM in the source's local surface frame and re-expresses it in the target's,
so that a detail keeps its orientation relative to the skin where the two heads' surfaces face
differently.
"""

from __future__ import annotations

import numpy as np


def _normalise(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def retarget_world(ndm_uv: np.ndarray, target_normals_uv: np.ndarray) -> np.ndarray:
    """Detailed target normals normalise(n_target + NDM). (T, T, 3) each -> (T, T, 3)."""
    return _normalise(target_normals_uv + ndm_uv).astype(np.float32)


def _frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An orthonormal tangent pair per normal, continuous for faces looking along +Z."""
    ref = np.broadcast_to(np.array([0.0, 1.0, 0.0]), n.shape)
    s = _normalise(np.cross(ref, n))
    return s, np.cross(n, s)


def retarget_tangent(ndm_uv: np.ndarray, source_normals_uv: np.ndarray,
                     target_normals_uv: np.ndarray) -> np.ndarray:
    """Transfer an NDM through local frames: the detailed source normal n_s + NDM written in
    (s, t, n) of the source, then rebuilt in the target's (s, t, n). (T, T, 3) each."""
    ns = _normalise(source_normals_uv)
    nt = _normalise(target_normals_uv)
    d = _normalise(ns + ndm_uv)
    ss, ts = _frame(ns)
    st, tt = _frame(nt)
    local = np.stack([np.sum(d * ss, -1), np.sum(d * ts, -1), np.sum(d * ns, -1)], axis=-1)
    out = local[..., :1] * st + local[..., 1:2] * tt + local[..., 2:] * nt
    return _normalise(out).astype(np.float32)
