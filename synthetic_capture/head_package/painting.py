"""An imported head's albedo and region labels, in its own UVs.

Without a texture the harness paints its layered albedo (synthetic_capture.head.albedo: base
tone, regional variation, blemishes, scar, brows, lips, eyes, markers) at each texel's material
canonical coordinates (mapping.py), so the layers land where the landmarks put the face. With a
texture (sRGB PNG/JPEG or linear EXR, image top = v = 1) it is the ``base`` layer and every
other layer but the markers is zero; the region labels then still come from the harness's
brow, lip and eye coverage through the same mapping (approximate on a foreign texture). The
markers are always painted on top: discs MARKER_DIAMETER_MM across on the neutral surface.
"""

from __future__ import annotations

import numpy as np

from ..head import anatomy, coords
from ..head.albedo import LAYERS, REGIONAL_STEP, Canvas, paint_layers
from ..head.fields import Bins
from ..head.regions import label_map

TEMPLATE_REGIONS = ("brow", "lip", "eye")


class PointCanvas(Canvas):
    """A Canvas (synthetic_capture.head.albedo) from per-texel material coordinates (T*T,)."""

    def __init__(self, mx: np.ndarray, my: np.ndarray, T: int):
        self.T = T
        self.mx, self.my = np.asarray(mx, np.float64), np.asarray(my, np.float64)
        self.qx, self.qy = anatomy.rest_map(self.mx, self.my)
        self.bins = Bins(self.qx, self.qy, cell=6.0)


def harness_canvas(T: int) -> Canvas:
    """The harness layout's canvas (the procedural head's, texel for texel)."""
    u, v = coords.texel_centres(T)
    return Canvas(coords.u_to_x(u), coords.v_to_y(v))


def harness_coarse_canvas(T: int) -> Canvas:
    Tc = T // REGIONAL_STEP
    c = (np.arange(Tc) + 0.5) / Tc
    return Canvas(coords.u_to_x(c), coords.v_to_y(c))


def marker_discs(texel_P, texel_N, covered, centres, normals, pix_mm, radius_mm):
    """Per marker, (flat texel indices, coverage in (0, 1]) of a disc of ``radius_mm`` around
    each centre (M, 3) on the neutral surface: texel_P, texel_N (T*T, 3) the texels' neutral
    positions and normals, pix_mm (M,) the texel size near each marker. Texels facing away
    from the marker's normal (the other lip, the other lid) are left out."""
    from scipy.spatial import cKDTree
    idx = np.flatnonzero(covered)
    tree = cKDTree(texel_P[idx])
    out = []
    for c, n, pix in zip(centres, normals, pix_mm):
        cand = idx[np.asarray(tree.query_ball_point(c, radius_mm + 2.0 * pix), np.int64)]
        cand = cand[texel_N[cand] @ n > 0.3]
        d = np.linalg.norm(texel_P[cand] - c, axis=1)
        cov = np.clip((radius_mm - d) / pix + 0.5, 0.0, 1.0)
        keep = cov > 0
        order = np.argsort(cand[keep])
        out.append((cand[keep][order], cov[keep][order]))
    return out


def painted(identity, canvas: Canvas, discs, coarse: Canvas | None):
    """The harness's layers and coverage masks (albedo.paint_layers)."""
    return paint_layers(identity, canvas, discs, coarse)


def textured(texture: np.ndarray, discs, marker_colour: np.ndarray) -> dict:
    """Layers of a package texture (T, T, 3) linear: ``base`` the texture, ``marker`` the
    discs over it, every other layer zero."""
    T = texture.shape[0]
    layers = {k: np.zeros((T, T, 3), np.float32) for k in LAYERS}
    layers["base"] = texture.astype(np.float32)
    mk = np.zeros(T * T)
    for i, cov in discs:
        mk[i] = np.maximum(mk[i], cov)
    sel = np.flatnonzero(mk > 0)
    flat = layers["marker"].reshape(-1, 3)
    flat[sel] = mk[sel, None] * (marker_colour[None, :] - texture.reshape(-1, 3)[sel])
    return layers, mk


def labels_of(masks: dict, T: int, covered: np.ndarray, keep=None) -> np.ndarray:
    """(T, T) uint8 region codes from coverage masks (only ``keep`` if given)."""
    if keep is not None:
        masks = {k: v for k, v in masks.items() if k in keep}
    return label_map(masks, T, covered.reshape(T, T))
