"""What an edit changed in the synthesised maps, so that only that is sent to the page.

A texel of the NDM and texture of 4.2 depends on the weights of the regions whose soft mask
covers it, and on nothing else (:class:`facedetail.synthesis.regions.RegionBlender`). So after
an edit the texels that can have changed are those under the support of a region whose weights
changed (moving one control point changes the 1-3 regions it drives). Each region's support is
boxed once per band of ``band`` rows; the changed set is sent as one rectangle per band, the
union of the changed regions' boxes there: (r0, c0, h, w) in texels, row 0 at v = 0.
"""

from __future__ import annotations

import numpy as np

Rect = tuple[int, int, int, int]
TOL = 1e-7     # a weight change below this is not sent (its texels move by < 1e-7 x the maps)


class MapDelta:
    """region_maps : (R, T, T) the soft region masks (Synthesizer.region_maps)."""

    def __init__(self, region_maps: np.ndarray, band: int = 64):
        maps = np.asarray(region_maps) != 0
        self.T = int(maps.shape[1])
        self.band = int(band)
        # per region: {band index: (r0, r1, c0, c1)} of its support's texels in that band
        self.boxes: list[dict[int, tuple[int, int, int, int]]] = []
        for m in maps:
            boxes = {}
            for b, r0 in enumerate(range(0, self.T, self.band)):
                part = m[r0:r0 + self.band]
                rows, cols = np.flatnonzero(part.any(axis=1)), np.flatnonzero(part.any(axis=0))
                if rows.size:
                    boxes[b] = (r0 + rows[0], r0 + rows[-1] + 1, cols[0], cols[-1] + 1)
            self.boxes.append(boxes)

    def full(self) -> list[Rect]:
        return [(0, 0, self.T, self.T)]

    @staticmethod
    def changed(w_old: np.ndarray, w_new: np.ndarray, tol: float = TOL) -> np.ndarray:
        """Indices of the regions whose weights moved by more than ``tol`` (a repeated edit's
        QP, warm-started, can differ in the last bits: invisible in a half float)."""
        return np.flatnonzero(np.abs(np.asarray(w_new) - np.asarray(w_old)).max(axis=1) > tol)

    def rects(self, regions) -> list[Rect]:
        """Region indices -> rectangles (r0, c0, h, w) covering every texel they blend."""
        union: dict[int, list[int]] = {}
        for k in regions:
            for b, (r0, r1, c0, c1) in self.boxes[k].items():
                u = union.setdefault(b, [r0, r1, c0, c1])
                u[:] = min(u[0], r0), max(u[1], r1), min(u[2], c0), max(u[3], c1)
        return [(int(r0), int(c0), int(r1 - r0), int(c1 - c0))
                for _, (r0, r1, c0, c1) in sorted(union.items())]
