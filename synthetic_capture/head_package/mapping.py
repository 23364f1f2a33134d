"""Where the harness's models sit on an imported head: canonical coordinates of its surface.

Every layer of the procedural head (albedo, regions, wrinkles, markers, the face region) is a
function of *material canonical coordinates* (mx, my) (synthetic_capture.head.coords). An
imported head gets them one of two ways:

``harness`` (uv_layout = "harness"): the mesh uses the harness's own UV layout (a fitted
    harness template, e.g. one written by ``facedetail head --export-package``): (mx, my)
    follow from the UVs exactly, as on the procedural head.
``landmarks`` (the default): from each surface point's position in the harness frame. A
    point's direction from the head centre, after dividing out the average head's per-axis
    size, gives *rest* coordinates exactly on the average head (its surface is built along such
    rays); a thin-plate spline fitted on the package's landmarks (their canonical positions are
    the standard ones) corrects them over the face, fading out within FADE canonical units
    outside the face region, so the back of the head keeps the plain projection; the rest
    coordinates are then carried to material ones by inverting the mouth's rest map (a closed
    mouth maps to the lips, never into the open slit).

Both are smooth functions of the surface, so vertices and texels agree.
"""

from __future__ import annotations

import numpy as np

from ..head import anatomy, coords
from ..head.fields import smoothstep
from ..head.identity import average_identity
from ..head.layout import FACE_X, FACE_Y
from ..head.markers import MARKER_IDS, landmarks

FADE = 60.0          # canonical units over which the landmark correction fades outside the face


def uv_to_material(uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The harness layout's material coordinates of UV points (N, 2)."""
    return coords.u_to_x(uv[:, 0]), coords.v_to_y(uv[:, 1])


def projected_rest(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Canonical (x, y) of points (N, 3) mm along their rays from the origin, after dividing
    out the average head's per-axis size (the average head's own rest coordinates)."""
    s = anatomy.world_scale(average_identity())
    Q = np.asarray(P, np.float64) / s
    x = coords.R0 * np.arctan2(Q[:, 0], Q[:, 2])
    y = coords.R0 * np.arctan2(Q[:, 1], np.hypot(Q[:, 0], Q[:, 2]))
    return x, y


def rest_to_material(qx: np.ndarray, qy: np.ndarray, iters: int = 48):
    """Invert anatomy.rest_map (which moves y only, monotonically, near the mouth): material
    (mx, my) with rest_map(mx, my) ~= (qx, qy)."""
    mx, my = np.array(qx, np.float64), np.array(qy, np.float64)
    m = anatomy.MOUTH
    band = m.h_up + anatomy.MOUTH_REACH + 4.0
    sel = np.flatnonzero((np.abs(mx) < m.x_out) & (np.abs(qy - m.y_in) < band + 2.0))
    if sel.size:
        x, q = mx[sel], qy[sel]
        lo, hi = np.full(len(sel), m.y_in - band - 4.0), np.full(len(sel), m.y_in + band + 4.0)
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            below = anatomy.rest_map(x, mid)[1] < q
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        my[sel] = 0.5 * (lo + hi)
    return mx, my


def face_window(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """1 over the face region, 0 from FADE canonical units outside it (smooth)."""
    out = np.maximum.reduce([np.abs(x) - FACE_X, FACE_Y[0] - y, y - FACE_Y[1],
                             np.zeros_like(x)])
    return smoothstep(FADE, 0.0, out)


class LandmarkMap:
    """Surface points (N, 3) mm in the harness frame -> material (mx, my), fitted on landmark
    positions (K, 3) with their standard ids (see the module docstring)."""

    def __init__(self, names, points_mm: np.ndarray):
        from scipy.interpolate import RBFInterpolator
        self.names = tuple(names)
        lm = landmarks()[[MARKER_IDS.index(n) for n in self.names]]
        tx, ty = anatomy.rest_map(lm[:, 0], lm[:, 1])            # where they rest
        bx, by = projected_rest(points_mm)
        base = np.stack([bx, by], 1)
        self.residual_at_fit = np.stack([tx, ty], 1) - base
        self._tps = RBFInterpolator(base, self.residual_at_fit, kernel="thin_plate_spline",
                                    degree=1)

    def __call__(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        bx, by = projected_rest(P)
        d = np.zeros((len(bx), 2))
        w = face_window(bx, by)
        on = np.flatnonzero(w > 0)
        for s in range(0, len(on), 1 << 18):
            i = on[s:s + (1 << 18)]
            d[i] = self._tps(np.stack([bx[i], by[i]], 1)) * w[i, None]
        return rest_to_material(bx + d[:, 0], by + d[:, 1])
