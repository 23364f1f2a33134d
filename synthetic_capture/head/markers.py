"""The painted markers: 26 blue discs at the landmarks the thesis tracks (its Fig. 21).

Each marker is defined on the shared UV layout: at the generic head's vertex nearest to its
canonical landmark (so the generic head carries it exactly), and on a subject's mesh at the
vertex nearest to that UV point. The disc is painted into the albedo around the subject's
marker vertex, MARKER_DIAMETER_MM across on the neutral surface, so it moves with the skin.
"""

from __future__ import annotations

import numpy as np

MARKER_IDS = ("forehead_l", "forehead_c", "forehead_r", "glabella",
              "brow_inner_l", "brow_outer_l", "brow_inner_r", "brow_outer_r",
              "eye_outer_l", "eye_inner_l", "eye_inner_r", "eye_outer_r",
              "cheekbone_l", "cheekbone_r", "cheek_l", "cheek_r",
              "nose_tip", "nose_wing_l", "nose_wing_r",
              "mouth_corner_l", "mouth_corner_r", "lip_upper", "lip_lower",
              "chin", "jaw_l", "jaw_r")
MARKER_DIAMETER_MM = 3.5
MARKER_COLOUR_LINEAR = np.array([0.012, 0.06, 0.46])      # a painted blue (sRGB ~ 30, 70, 180)

# canonical (material) landmark positions; "_l" is the subject's left, +x
_LEFT = {
    "forehead": (34.0, 58.0), "brow_inner": (18.0, 24.0), "brow_outer": (50.0, 22.5),
    "eye_outer": (69.0, 6.0), "eye_inner": (17.0, 4.5), "cheekbone": (56.0, -17.0),
    "cheek": (40.0, -41.0), "nose_wing": (15.5, -29.0), "mouth_corner": (31.5, -58.0),
    "jaw": (78.0, -89.0),
}
_MIDDLE = {"forehead_c": (0.0, 63.0), "glabella": (0.0, 19.0), "nose_tip": (0.0, -20.0),
           "lip_upper": (0.0, -49.0), "lip_lower": (0.0, -63.0), "chin": (0.0, -84.0)}


def landmarks() -> np.ndarray:
    """(M, 2) canonical material positions of the markers, in MARKER_IDS order."""
    out = []
    for mid in MARKER_IDS:
        if mid in _MIDDLE:
            out.append(_MIDDLE[mid])
        else:
            base, side = mid.rsplit("_", 1)
            x, y = _LEFT[base]
            out.append((x if side == "l" else -x, y))
    return np.array(out, np.float64)


def nearest_vertices(uv_vertices: np.ndarray, uv_points: np.ndarray) -> np.ndarray:
    """Index of the vertex nearest to each UV point, distances measured in canonical units."""
    from scipy.spatial import cKDTree

    from .coords import u_to_x, v_to_y

    def canon(uv):
        return np.stack([u_to_x(uv[:, 0]), v_to_y(uv[:, 1])], 1)

    return cKDTree(canon(uv_vertices)).query(canon(np.atleast_2d(uv_points)))[1].astype(np.int64)
