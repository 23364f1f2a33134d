"""The editing constraint of thesis 4.3.1: control points move only within the prototypes' range.

The thesis: "We use the 3D geometry reconstructed from our prototype image as constraints. Each
control point can only be moved in the range of constraint." The range chosen here is, per
marker, the convex hull of that marker's positions over the m prototypes (``mode="hull"``): the
smallest convex set containing every position the prototypes show, and exactly the set a
single marker could reach by blending prototypes (4.1) if it were alone. A request outside is
moved to the nearest point of the hull, found as the same simplex-constrained least-squares
problem as 4.1 (:func:`facedetail.synthesis.blend_weights.simplex_qp`, the same solvers), so
flat, collinear or coincident prototype positions (a marker that hardly moves) need no special
case. ``mode="box"`` is the per-axis min/max box of the positions, a looser alternative.

A projection whose QP did not converge gives a point of the hull that need not be the nearest:
with ``strict`` it raises :class:`~facedetail.synthesis.blend_weights.BlendNotConverged`;
otherwise its report entry says so (``converged: False``, solver, iterations, message).

Markers are clamped independently; the joint configuration is projected onto the joint hull by
the blend weights afterwards (4.1), as in the thesis.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from facedetail.errors import InputError
from facedetail.synthesis.blend_weights import BlendNotConverged, simplex_qp


class PrototypeRange:
    """Per-marker range of the prototypes' positions.

    prototype_markers : (m, M, 3) float64 mm, marker positions of the m prototypes;
    marker_ids : optional (M,) names used in the report (default: indices); mode : "hull" | "box";
    tol_mm : a request within this distance of the range counts as inside and is kept as is;
    solver : the QP solver of the hull projection (default: blend_weights.DEFAULT_SOLVER);
    strict : raise if a projection's QP does not converge (default: report it).
    """

    def __init__(self, prototype_markers, *, marker_ids=None, mode="hull", tol_mm=1e-6,
                 solver=None, strict=False):
        P = np.asarray(prototype_markers, dtype=np.float64)
        if P.ndim != 3 or P.shape[2] != 3 or P.shape[0] < 1 or not np.isfinite(P).all():
            raise InputError(None, "editing.prototype_markers", f"expected finite (m, M, 3) positions, got {P.shape}")
        if mode not in ("hull", "box"):
            raise InputError(None, "editing.mode", f"expected 'hull' or 'box', got {mode!r}")
        self.positions = P
        self.mode = mode
        self.tol_mm = float(tol_mm)
        self.solver = solver
        self.strict = bool(strict)
        self.marker_ids = tuple(marker_ids) if marker_ids is not None else tuple(range(P.shape[1]))
        if len(self.marker_ids) != P.shape[1]:
            raise InputError(None, "editing.marker_ids", f"expected {P.shape[1]} ids, got {len(self.marker_ids)}")
        self.lower, self.upper = P.min(axis=0), P.max(axis=0)
        # facets of each full-dimensional hull: a quick inside test before any projection
        self._facets = [self._hull_facets(P[:, j]) for j in range(P.shape[1])] if mode == "hull" else None

    @staticmethod
    def _hull_facets(points):
        centred = points - points.mean(axis=0)
        if len(points) < 4 or np.linalg.svd(centred, compute_uv=False)[2] <= 1e-9 * max(np.abs(centred).max(), 1e-300):
            return None  # flat, collinear or a point: projection only
        try:
            return ConvexHull(points).equations  # (F, 4): n . x + c <= 0 inside, n unit
        except QhullError:
            return None

    def _project(self, j, x):
        """Nearest point of marker j's hull to x (3,): the 4.1 QP with G = positions (3, m).
        -> (point (3,), None if the QP converged else {converged, solver, iterations, message})."""
        G = self.positions[:, j].T
        centre = G.mean(axis=1)
        Gc, xc = G - centre[:, None], x - centre
        w, iterations, _, _, converged, used, _ = simplex_qp(Gc.T @ Gc, Gc.T @ xc, solver=self.solver)
        if converged:
            return G @ w, None
        message = "the hull projection's QP did not converge; the clamped point is in the " \
                  "range but not certified nearest"
        if self.strict:
            raise BlendNotConverged(f"marker {self.marker_ids[j]}: {message} ({used}, "
                                    f"{iterations} iterations)")
        return G @ w, {"converged": False, "solver": used, "iterations": iterations, "message": message}

    def clamp(self, requested):
        """requested : (M, 3) float64 mm -> (clamped (M, 3) float64, report). Requests inside the
        range are returned bit for bit; the report lists the moved markers as dicts
        {marker, requested, clamped, distance_mm}, plus {converged: False, solver, iterations,
        message} where the projection's QP did not converge (see the module docstring)."""
        X = np.asarray(requested, dtype=np.float64)
        if X.shape != self.positions.shape[1:] or not np.isfinite(X).all():
            raise InputError(None, "editing.requested", f"expected finite {self.positions.shape[1:]}, got {X.shape}")
        out = X.copy()
        report = []
        for j, x in enumerate(X):
            failed = None
            if self.mode == "box":
                c = np.clip(x, self.lower[j], self.upper[j])
            else:
                facets = self._facets[j]
                if facets is not None and (facets[:, :3] @ x + facets[:, 3]).max() <= self.tol_mm:
                    continue  # inside the hull (or within tol of it)
                c, failed = self._project(j, x)
            distance = float(np.linalg.norm(c - x))
            if distance > self.tol_mm:
                out[j] = c
                report.append({"marker": self.marker_ids[j], "requested": x.tolist(), "clamped": c.tolist(),
                               "distance_mm": distance, **(failed or {})})
        return out, report
