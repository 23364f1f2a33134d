"""The thesis's image-space path scored: the NDM in the neutral's center image (3.3), and the
marker-driven Beier–Neely alignment it rests on, against the true correspondence.

The truth's per-pixel UV says which surface point each pixel sees, in every expression: the
neutral pixel p and the expression pixel q see the same point where uv_exp(q) = uv_neu(p)
(``true_correspondence``: nearest UV, refined to a fraction of a pixel through the UV map's
local Jacobian). Then

- the true image-space NDM at p is n_exp(q) − n_neu(p), so an estimated NDM d(p) is scored by
  the angle between n_neu(p) + d(p) and n_exp(q) (as in UV space);
- an alignment (a backward map p -> q̂) has an error |q̂ − q| in pixels: ``marker_beier_neely``
  (the thesis's, driven by the markers) beside ``none`` (no alignment: q̂ = p), on all the
  compared pixels and on the ``moving`` ones (whose surface point moved more than MOVING_PX:
  elsewhere no alignment is exact, and a warp can only add error).

Columns are scored like for like (validation.scoring.comparison): on the neutral's skin pixels
where the correspondence exists and every compared reconstruction has an NDM. The expressions are
visited by validation.scoring.center_view's pass, which reads each truth view and reconstruction
layer once for all its scores.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.ndimage import map_coordinates
from scipy.spatial import cKDTree

from facedetail.acquisition.warp import marker_alignment_map
from validation.scoring.comparison import NONE, common_valid, coverage, share
from validation.scoring.metrics_normals import angular_stats, ndm_angular_error_deg
from validation.scoring.metrics_stats import summary_stats

MAX_STEP_PX = 1.5    # a correspondence further than this from its nearest pixel is not trusted
MOVING_PX = 0.5      # pixels whose surface point moved further than this: the ``moving`` subset
ALIGN_STRIDE = 4     # the alignment error is taken on every 4th pixel each way (its cost)
ALIGNMENTS = ("marker_beier_neely", NONE)


def _newton_step(uv_dst: np.ndarray, x: np.ndarray, y: np.ndarray,
                 target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One Newton step from destination pixels (x, y) (N,) towards the UVs ``target`` (N, 2)
    through the UV map's Jacobian there (central differences): (dx, dy, ok) (N,)."""
    du_dx = 0.5 * (uv_dst[y, x + 1] - uv_dst[y, x - 1])
    du_dy = 0.5 * (uv_dst[y + 1, x] - uv_dst[y - 1, x])
    det = du_dx[:, 0] * du_dy[:, 1] - du_dy[:, 0] * du_dx[:, 1]
    ok = np.abs(det) > 1e-18
    r = target - uv_dst[y, x]
    safe = np.where(ok, det, 1.0)
    dx = (du_dy[:, 1] * r[:, 0] - du_dy[:, 0] * r[:, 1]) / safe
    dy = (-du_dx[:, 1] * r[:, 0] + du_dx[:, 0] * r[:, 1]) / safe
    return dx, dy, ok


def true_correspondence(uv_src: np.ndarray, where: np.ndarray, uv_dst: np.ndarray,
                        mask_dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each pixel of ``where`` (H, W) in the source image, the (x, y) position in the
    destination image that sees the same surface point.

    uv_src, uv_dst : (H, W, 2) per-pixel surface UVs; mask_dst : (H, W) bool, pixels of the
    destination with a surface. Returns (xy (N, 2) float64 in ``where``'s row-major order,
    ok (N,) bool: found, with the destination's 3×3 neighbourhood on the surface).

    The nearest destination pixel in UV, then one Newton step through the UV map's Jacobian.
    A pixel whose point moved less than half a pixel is found from its own position (the same
    step, without the nearest-neighbour search: most of a head does not move).
    """
    H, W = mask_dst.shape
    inner = cv2.erode(mask_dst.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    inner[[0, -1], :] = inner[:, [0, -1]] = False       # central differences need both sides
    uv_dst = uv_dst.astype(np.float64)
    target = uv_src[where].astype(np.float64)
    py, px = np.nonzero(where)
    x, y = px.copy(), py.copy()
    dx, dy, ok = np.zeros(len(x)), np.zeros(len(x)), np.zeros(len(x), bool)
    here = inner[py, px]
    sx, sy, sok = _newton_step(uv_dst, px[here], py[here], target[here])
    small = sok & (np.hypot(sx, sy) <= 0.5)
    still = np.flatnonzero(here)[small]
    dx[still], dy[still], ok[still] = sx[small], sy[small], True
    rest = np.flatnonzero(~ok)
    iy, ix = np.nonzero(inner)
    if len(rest) and len(iy):
        _, k = cKDTree(uv_dst[iy, ix]).query(target[rest], workers=-1)
        x[rest], y[rest] = ix[k], iy[k]
        dx[rest], dy[rest], ok[rest] = _newton_step(uv_dst, x[rest], y[rest], target[rest])
    ok &= np.hypot(dx, dy) <= MAX_STEP_PX
    xy = np.column_stack([x + np.where(ok, dx, 0.0), y + np.where(ok, dy, 0.0)])
    return xy, ok


def _bilinear(img: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(N, C) samples of an (H, W, C) image at float pixel positions (N, 2) (x, y)."""
    coords = [xy[:, 1], xy[:, 0]]
    return np.stack([map_coordinates(img[..., c].astype(np.float64), coords, order=1,
                                     mode="nearest") for c in range(img.shape[2])], axis=1)


def _center_px(recon, e: str, cam, marker_vertices) -> tuple[np.ndarray, np.ndarray]:
    """The markers of ``e`` projected into the center view as the method does it (a marker
    not found sits where the coarse head puts it), and which were found."""
    pos, found = recon.markers(e)
    coarse = recon.coarse_mesh(e).vertices
    return cam.project(np.where(found[:, None], pos, coarse[marker_vertices])), found


class NeutralImage:
    """What every expression's image-space scores share: the neutral's truth on its skin
    pixels and its markers in the center view (from ``markers_from``, the reconstruction whose
    markers drive the alignment: every method of a run shares them)."""

    def __init__(self, scorer, markers_from):
        truth, self.cam = scorer.truth, scorer.capture.cameras["center"]
        self.mv = scorer.capture.markers.vertex_indices
        self.ids = list(markers_from.marker_ids)
        self.markers_from = markers_from
        tn = truth.view(truth.neutral, "center")
        self.skin = tn.mask & (tn.labels == scorer.codes["skin"])
        self.uv, self.normal = tn.uv, tn.normal
        self.px, self.found = _center_px(markers_from, truth.neutral, self.cam, self.mv)
        H, W = self.skin.shape
        yy, xx = np.mgrid[:H, :W]
        self.grid = (yy % ALIGN_STRIDE == 0) & (xx % ALIGN_STRIDE == 0)

    def rows(self, scorer, e: str, te, layers: dict) -> tuple[dict, dict]:
        """Expression ``e``'s scores: ({column: (errors, wrinkle errors, coverage)} of the
        reconstructions' center layers ``layers`` ({column: layers}) and ``none``,
        {alignment: (errors px, errors px of the moving pixels)}). ``te``: its truth view."""
        xy, ok = true_correspondence(self.uv, self.skin, te.uv, te.mask)
        sel = np.zeros(self.skin.shape, bool)
        sel[self.skin] = ok
        pts = xy[ok]                                   # (N, 2) in sel's row-major order
        n_exp = _bilinear(te.normal, pts)
        n_exp /= np.maximum(np.linalg.norm(n_exp, axis=1, keepdims=True), 1e-12)
        wr_uv = scorer.wrinkles(e)
        T = wr_uv.shape[0]
        uvp = self.uv[sel]
        wr = wr_uv[np.clip((uvp[:, 1] * T).astype(int), 0, T - 1),
                   np.clip((uvp[:, 0] * T).astype(int), 0, T - 1)]
        common = common_valid([v["ndm_valid"] for v in layers.values()], sel)
        c = common[sel]
        n0 = self.normal[sel][c]
        cols = {m: v["ndm"][sel][c] for m, v in layers.items()}
        cols[NONE] = np.zeros_like(n0)
        out = {}
        for m, d in cols.items():
            err = ndm_angular_error_deg(n0, d, n_exp[c])
            cov = coverage(layers[m]["ndm_valid"] if m in layers else common, sel)
            out[m] = (err, err[wr[c]], cov)
        return out, self._alignment(e, sel, pts)

    def _alignment(self, e: str, sel: np.ndarray, pts: np.ndarray) -> dict:
        """The alignments' errors (px) on the ALIGN_STRIDE grid of ``sel``'s pixels."""
        on = self.grid[sel]
        sub = sel & self.grid
        p, q_true = np.argwhere(sub)[:, ::-1].astype(np.float64), pts[on]
        errs = {NONE: np.hypot(*(p - q_true).T)}
        px, found = _center_px(self.markers_from, e, self.cam, self.mv)
        bn = marker_alignment_map(self.ids, px, found, self.px, self.found, sel.shape, where=sub)
        if bn is not None:
            q = np.column_stack([bn[0][sub], bn[1][sub]])
            errs["marker_beier_neely"] = np.hypot(*(q - q_true).T)
        moving = errs[NONE] > MOVING_PX
        return {a: (d, d[moving]) for a, d in errs.items()}


class ImagePool:
    """Pools NeutralImage.rows over the expressions."""

    def __init__(self):
        self.cols: dict = {}
        self.aligned: dict = {a: ([], [], {}) for a in ALIGNMENTS}

    def add(self, e: str, rows: dict, align: dict) -> None:
        for m, (err, wr_err, cov) in rows.items():
            p = self.cols.setdefault(m, ([], [], [], {}))
            p[0].append(err)
            p[1].append(wr_err)
            p[2].append(cov)
            if len(wr_err):
                p[3][e] = {"wrinkle": {"angular_error_deg": {"median": float(np.median(wr_err))}}}
        for a, (d, mv_d) in align.items():
            self.aligned[a][0].append(d)
            self.aligned[a][1].append(mv_d)
            self.aligned[a][2][e] = {"median": float(np.median(d))} if len(d) else {}

    def metrics(self) -> tuple[dict, dict]:
        """(ndm_image metrics by column, alignment metrics by alignment)."""
        ndm = {}
        for m, (skin, wrinkle, cover, per_expr) in self.cols.items():
            ndm[m] = {"skin": {"angular_error_deg": angular_stats(np.concatenate(skin))},
                      "wrinkle": {"angular_error_deg": angular_stats(np.concatenate(wrinkle))},
                      "expression": per_expr,
                      ("compared_share" if m == NONE else "coverage"): share(cover)}
        keys = ("mean", "median", "p90", "max")
        alignment = {a: {"px": summary_stats(np.concatenate(d), keys),
                         "moving": {"px": summary_stats(np.concatenate(mv), keys)},
                         "expression": per}
                     for a, (d, mv, per) in self.aligned.items() if d}
        return ndm, alignment
