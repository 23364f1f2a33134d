"""Identify the painted markers in the stereo pair, in 3D, and keep their ids across expressions.

Every left detection is paired with every right detection; a pair is a candidate when its linear
triangulation (thesis 3.1) reprojects within ``epipolar_px`` in both views. Candidates are then
assigned to the marker ids by the Hungarian method on 3D distance to a prediction: for the neutral,
the generic head's markers, aligned to the candidates by a similarity transform that is refined
over a few rounds; for an expression, the neutral's triangulated markers. A marker with no
candidate within ``max_distance_mm`` is *missing*; one whose best and second-best candidates are
about equally close, or whose candidate shares a detection with another marker's, is *ambiguous*.
Then ``grow`` places the missing and ambiguous markers one at a time, each predicted from the
motion of the markers found so far, where a single free candidate lies near that prediction.
None is guessed: ``found`` stays False for the markers it cannot place that way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from facedetail.acquisition.marker_detection import Detections
from facedetail.acquisition.triangulation import reprojection_residuals, triangulate
from facedetail.geometry.cameras import Camera
from facedetail.geometry.similarity import similarity


@dataclass
class StereoMarkers:
    """positions_mm (M, 3) float64 (rows of markers not found are 0 and must not be used),
    found (M,) bool, status (M,) str in {"ok", "missing", "ambiguous"},
    pixels (2, M, 2) float64 left/right detections, residual_px (M,) float64 (max over views)."""

    positions_mm: np.ndarray
    found: np.ndarray
    status: tuple[str, ...]
    pixels: np.ndarray
    residual_px: np.ndarray


def stereo_candidates(det_l: Detections, det_r: Detections, cam_l: Camera, cam_r: Camera,
                      epipolar_px: float):
    """All left/right detection pairs consistent with the calibration.

    Returns (pairs (K, 2) int indices into det_l/det_r, points (K, 3) mm, residual (K,) px).
    """
    nl, nr = len(det_l.centroids), len(det_r.centroids)
    if nl == 0 or nr == 0:
        return np.zeros((0, 2), int), np.zeros((0, 3)), np.zeros(0)
    il, ir = np.meshgrid(np.arange(nl), np.arange(nr), indexing="ij")
    il, ir = il.ravel(), ir.ravel()
    P = np.stack([cam_l.P, cam_r.P])
    pix = np.stack([det_l.centroids[il], det_r.centroids[ir]])
    tri = triangulate(P, pix)  # thesis 3.1, with degenerate pairs flagged rather than raised
    X = tri.points
    res = reprojection_residuals(P, pix, X).max(axis=0)
    in_front = (cam_l.depth(X) > 0) & (cam_r.depth(X) > 0)
    keep = tri.valid & (res < epipolar_px) & in_front
    return np.stack([il[keep], ir[keep]], axis=1), X[keep], res[keep]


def assign(predicted: np.ndarray, pairs: np.ndarray, points: np.ndarray, residual: np.ndarray,
           det_pixels: tuple[np.ndarray, np.ndarray], *, max_distance_mm: float,
           ambiguity_ratio: float = 1.5) -> StereoMarkers:
    """Assign candidates (K) to predicted marker positions (M, 3) by the Hungarian method."""
    M = len(predicted)
    pos = np.zeros((M, 3))
    found = np.zeros(M, bool)
    status = ["missing"] * M
    pix = np.zeros((2, M, 2))
    res = np.zeros(M)
    if len(points):
        dist = np.linalg.norm(predicted[:, None, :] - points[None, :, :], axis=2)  # (M, K)
        cost = np.where(dist <= max_distance_mm, dist, 1e6)
        rows, cols = linear_sum_assignment(cost)
        used_l: dict[int, int] = {}
        used_r: dict[int, int] = {}
        for m, k in zip(rows, cols):
            if cost[m, k] >= 1e6:
                continue
            others = np.delete(dist[m], k)
            rival = others.min() if len(others) else np.inf
            # another candidate about as close as the chosen one: do not guess between them
            if rival < ambiguity_ratio * dist[m, k] and rival <= max_distance_mm:
                status[m] = "ambiguous"
                continue
            status[m] = "ok"
            found[m] = True
            pos[m] = points[k]
            pix[0, m] = det_pixels[0][pairs[k, 0]]
            pix[1, m] = det_pixels[1][pairs[k, 1]]
            res[m] = residual[k]
            for used, idx in ((used_l, pairs[k, 0]), (used_r, pairs[k, 1])):
                if idx in used:  # one detection claimed by two markers: neither is trusted
                    for mm in (used[idx], m):
                        status[mm], found[mm] = "ambiguous", False
                used[idx] = m
    return StereoMarkers(pos, found, tuple(status), pix, res)


def _propagate(prior: np.ndarray, result: StereoMarkers, radius_mm: float) -> np.ndarray:
    """Predict every marker by moving its prior with the Gaussian-weighted mean displacement of
    the markers found so far (skin moves smoothly between neighbouring markers). (M, 3)."""
    d = result.positions_mm[result.found] - prior[result.found]
    dist = np.linalg.norm(prior[:, None, :] - prior[None, result.found, :], axis=2)
    w = np.exp(-(dist / radius_mm) ** 2)
    return prior + (w @ d) / np.maximum(w.sum(axis=1, keepdims=True), 1e-12)


def identify_stereo(det_l: Detections, det_r: Detections, cam_l: Camera, cam_r: Camera,
                    predicted: np.ndarray, *, align: bool, epipolar_px: float = 2.0,
                    max_distance_mm: float = 6.0, first_gate_mm: float = 30.0,
                    rounds: int = 4) -> StereoMarkers:
    """Identify markers in a stereo pair.

    predicted : (M, 3) mm, prior marker positions: the generic head's markers (``align=True``:
    a similarity transform to the candidates is refined first, since the generic head is only
    roughly where the subject is), or the neutral's markers (``align=False``). Then the
    prediction follows the smooth displacement of the markers matched so far. The gate narrows
    from ``first_gate_mm`` to ``max_distance_mm`` over ``rounds``.
    """
    pairs, points, residual = stereo_candidates(det_l, det_r, cam_l, cam_r, epipolar_px)
    pixels = (det_l.centroids, det_r.centroids)
    prior = np.asarray(predicted, np.float64)
    pred, gate = prior, first_gate_mm
    if align:  # the generic head placed on the subject by a similarity transform
        for _ in range(rounds):
            result = assign(pred, pairs, points, residual, pixels, max_distance_mm=gate,
                            ambiguity_ratio=1.0)
            if result.found.sum() < 4:
                break
            s, R, t = similarity(prior[result.found], result.positions_mm[result.found])
            pred = s * prior @ R.T + t
            gate = max(max_distance_mm, 0.5 * gate)
        prior, gate = pred, max(max_distance_mm, 0.5 * first_gate_mm)
    # then non-rigidly: the subject's face (or the expression) differs from the prior smoothly
    for _ in range(rounds):
        result = assign(pred, pairs, points, residual, pixels, max_distance_mm=gate,
                        ambiguity_ratio=1.0)
        if result.found.sum() < 4:
            break
        pred = _propagate(prior, result, radius_mm=30.0)
        gate = max(max_distance_mm, 0.5 * gate)
    result = assign(pred, pairs, points, residual, pixels, max_distance_mm=max_distance_mm)
    return grow(prior, result, pairs, points, residual, pixels, gate_mm=first_gate_mm)


def grow(prior: np.ndarray, result: StereoMarkers, pairs: np.ndarray, points: np.ndarray,
         residual: np.ndarray, det_pixels: tuple[np.ndarray, np.ndarray], *, gate_mm: float,
         radius_mm: float = 30.0, ambiguity_ratio: float = 1.5,
         same_mm: float = 1.0) -> StereoMarkers:
    """Markers the assignment left out, found one at a time from their found neighbours.

    A marker that moved far from its prior (a dropped jaw's chin: 25 mm) can lose its candidate
    to a neighbour's prior that lies nearer to it, and then nothing predicts it well enough for
    the final gate. Here the missing or ambiguous marker nearest to the found ones (by the
    weights of ``_propagate``) is predicted from their motion, and takes the nearest candidate
    whose detections no found marker uses, if it lies within ``gate_mm`` and no other free
    candidate (farther than ``same_mm`` from it: a blob split in two in one view gives two
    candidates at one point) is within ``ambiguity_ratio`` times its distance (else the next
    nearest marker is tried); then the prediction is made again with it, until no missing
    marker can be placed. prior (M, 3); the rest as ``assign``'s. Returns the StereoMarkers
    with the markers it placed ("ok")."""
    pos, found = result.positions_mm.copy(), result.found.copy()
    status, pix, res = list(result.status), result.pixels.copy(), result.residual_px.copy()
    cand_px = (det_pixels[0][pairs[:, 0]], det_pixels[1][pairs[:, 1]]) if len(pairs) else None
    while cand_px is not None and 4 <= found.sum() < len(found):
        free = np.ones(len(points), bool)
        for v in (0, 1):                     # a detection a found marker uses is taken
            taken = pix[v, found]
            free &= ~np.any(np.all(cand_px[v][:, None, :] == taken[None], axis=2), axis=1)
        if not free.any():
            break
        cur = StereoMarkers(pos, found, tuple(status), pix, res)
        pred = _propagate(prior, cur, radius_mm)
        dist = np.linalg.norm(prior[:, None, :] - prior[None, found, :], axis=2)
        support = np.exp(-(dist / radius_mm) ** 2).sum(axis=1)
        pts = points[free]
        for m in sorted(np.flatnonzero(~found), key=lambda i: -support[i]):
            d = np.linalg.norm(pts - pred[m], axis=1)
            b = int(np.argmin(d))
            # a rival is another point: one blob seen twice in a view gives two candidates
            # within a fraction of a millimetre of each other (markers lie >= 15 mm apart)
            apart = np.linalg.norm(pts - pts[b], axis=1) > same_mm
            rival = d[apart].min() if apart.any() else np.inf
            if d[b] <= gate_mm and rival >= ambiguity_ratio * d[b]:
                break
        else:
            break                            # no missing marker can be placed
        k = int(np.flatnonzero(free)[b])
        pos[m], found[m], status[m] = points[k], True, "ok"
        pix[0, m], pix[1, m], res[m] = cand_px[0][k], cand_px[1][k], residual[k]
    return StereoMarkers(pos, found, tuple(status), pix, res)
