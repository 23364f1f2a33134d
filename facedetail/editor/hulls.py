"""The range of each control point drawn as a faint hull (thesis 4.3.1).

The range is the convex hull of a marker's positions over the m prototypes
(:class:`facedetail.synthesis.editing.PrototypeRange`, ``mode="hull"``); the page draws its
triangles. Flat, collinear or coincident positions (a marker that hardly moves) have no 3D hull:
qhull's joggle ("QJ") still gives triangles over the same points, and with fewer than four
points the triangle (or nothing) is drawn, beside the positions themselves as dots.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError


def hull_triangles(points: np.ndarray) -> list[list[int]]:
    """points (m, 3) mm -> triangles as index triples into ``points`` (may be empty)."""
    P = np.asarray(points, np.float64)
    if len(P) < 3:
        return []
    if len(P) == 3:
        return [[0, 1, 2]]
    for options in ("", "QJ"):
        try:
            return ConvexHull(P, qhull_options=options or None).simplices.tolist()
        except (QhullError, ValueError):
            continue
    return []


def marker_ranges(prototype_markers: np.ndarray) -> list[dict]:
    """(m, M, 3) prototype marker positions -> per marker {"points": (m, 3) list, "triangles"}."""
    P = np.asarray(prototype_markers, np.float64)
    return [{"points": P[:, j].tolist(), "triangles": hull_triangles(P[:, j])}
            for j in range(P.shape[1])]
