"""Into the harness's frame (mm, +Y up, the face looking along +Z, the head about the origin).

``align = "landmarks"``: the rigid motion (rotation and translation, no scale: the units give
the size) that best carries the package's landmarks onto the same landmarks of the harness's
average head (least squares, Kabsch). ``"transform"``: the package's own rotation (degrees
about X, then Y, then Z) and translation. ``"none"``: the meshes are already in the frame.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from ..head import anatomy
from ..head.identity import average_identity
from ..head.markers import MARKER_IDS, landmarks

HEAD_SPAN_MM = (100.0, 1000.0)      # plausible bounding-box diagonal of a head or face scan


@cache
def average_landmarks_mm() -> np.ndarray:
    """(M, 3) the standard landmarks (MARKER_IDS order) on the harness's average neutral head."""
    lm = landmarks()
    ident = average_identity()
    return anatomy.neutral_positions(lm[:, 0], lm[:, 1], ident) * anatomy.world_scale(ident)


def target_landmarks(names) -> np.ndarray:
    """(K, 3) the average head's landmarks of these standard ids."""
    idx = [MARKER_IDS.index(n) for n in names]
    return average_landmarks_mm()[idx]


def rotation_xyz(deg) -> np.ndarray:
    """(3, 3) rotation about X, then Y, then Z, by the angles in degrees."""
    ax, ay, az = np.radians(np.asarray(deg, np.float64))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (3, 3) and translation t (3,) minimising sum |R src + t - dst|^2 (K >= 3)."""
    cs, cd = src.mean(0), dst.mean(0)
    H = (src - cs).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cd - R @ cs


def span_mm(P: np.ndarray) -> float:
    """The bounding-box diagonal of points (N, 3)."""
    return float(np.linalg.norm(P.max(0) - P.min(0)))


class Frame:
    """p_harness = R (scale * p_file) + t, for every mesh of the package."""

    def __init__(self, scale: float, R: np.ndarray | None = None, t: np.ndarray | None = None):
        self.scale = float(scale)
        self.R = np.eye(3) if R is None else np.asarray(R, np.float64)
        self.t = np.zeros(3) if t is None else np.asarray(t, np.float64)

    @property
    def identity(self) -> bool:
        return self.scale == 1.0 and np.array_equal(self.R, np.eye(3)) and not self.t.any()

    def apply(self, P: np.ndarray) -> np.ndarray:
        if self.identity:
            return np.asarray(P, np.float64).copy()
        return (self.scale * np.asarray(P, np.float64)) @ self.R.T + self.t

    def as_dict(self) -> dict:
        return {"scale_mm_per_unit": self.scale, "rotation": self.R.tolist(),
                "translation_mm": self.t.tolist()}
