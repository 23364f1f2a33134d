"""Radial-basis-function scattered-data interpolation of 3D displacements (thesis 4.3).

The thesis deforms the generic head with::

    S(p) = sum_i c_i phi(||p - p_i||) + M p + t,     phi(r) = exp(-r / 64), r in mm    # Sec. 4.3

It prints the affine part as ``M(||p - p_i||) + t``; an affine term of a function of p is
``M p + t`` (M a 3x3 matrix, t a 3-vector), and that is what is implemented. The coefficients
come from the interpolation conditions ``S(p_i) = u_i`` plus the usual side conditions that make
the system square and the affine part exact::

    [ Phi   P ] [ c ]   [ u ]        Phi_ij = phi(||p_i - p_j||),   P = [p_i^T 1]  (N x 4)
    [ P^T   0 ] [ a ] = [ 0 ]        a = [M^T; t^T]                                (4 x 3)

phi(r) = e^(-r/64) is the Matern-1/2 (exponential) kernel, strictly positive definite in 3D, so
the system is nonsingular when the centres are distinct and not coplanar (P of rank 4). An
affine displacement field is reproduced exactly (c = 0). ``phi="r"`` (the polyharmonic
biharmonic spline of 3D, conditionally positive definite of order 1) is offered as a variant,
and so is ``phi="gauss16"``, φ(r) = e^(-(r/16)²): a smooth kernel of short reach. The thesis's
kernel spreads each marker's motion over the face (reach 64 mm) and has a cusp at every centre;
skin slides smoothly and locally (a brow raiser moves the lower forehead, not the scalp), and
with gauss16 a marker's motion fades within about one marker spacing, beyond which the affine
part carries the head. The stereo coarse stage starts from it (reconstruct.ReconParams.
stereo_prior_rbf; the figures are in docs/design.md §5). The Gaussian is strictly positive
definite, so the system stays nonsingular under the same conditions.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from facedetail.errors import InputError
from facedetail.geometry.similarity import robust_rigid, similarity

_KERNELS = {
    "exp64": lambda r: np.exp(r * (-1.0 / 64.0)),  # phi(r) = e^(-r/64), r in mm  # Sec. 4.3
    "r": lambda r: r,  # biharmonic spline in 3D (a variant, not the thesis)
    "gauss16": lambda r: np.exp(-np.square(r * (1.0 / 16.0))),  # smooth, local (a variant)
}
KERNELS = tuple(_KERNELS)
_DEFINITE = ("exp64", "gauss16")   # strictly positive definite: they need no affine part
#: how a head can be moved onto markers (``deform``): an RBF of one of the KERNELS, or
#: "sim_gauss16", a similarity and then Gaussian kernels alone, or "rigid_gauss16", the same
#: with the neutral's size and a robust rigid motion from it (``deform_similar``)
_SIMILAR = ("sim_gauss16", "rigid_gauss16")
DEFORMATIONS = (*KERNELS, *_SIMILAR)


def _as_points(x, field, n_cols=3):
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != n_cols:
        raise InputError(None, field, f"expected (N, {n_cols}) array, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise InputError(None, field, "contains NaN or infinity")
    return a


class RBFDeformer:
    """S : R^3 -> R^3 interpolating ``values`` at ``centres`` (thesis 4.3).

    centres : (N, 3) float64 mm, N >= 4, distinct, not coplanar; values : (N, 3) float64 (mm
    displacements); phi : "exp64" (thesis), "gauss16" or "r". ``min_separation_mm`` : centres
    closer than this are duplicates (InputError); ``chunk`` : points per block in ``__call__``;
    ``affine`` False: no affine part (exp64 and gauss16 only, N >= 1, S = 0 far from the centres).
    Attributes: coeffs (N, 3), affine (4, 3) = [M^T; t^T], so S(p) = Phi(p) coeffs + [p 1] affine.
    """

    def __init__(self, centres, values, *, phi="exp64", min_separation_mm=1e-6, chunk=32768,
                 affine: bool = True):
        centres = _as_points(centres, "rbf.centres")
        values = _as_points(values, "rbf.values")
        if values.shape[0] != centres.shape[0]:
            raise InputError(None, "rbf.values",
                             f"expected {centres.shape[0]} rows like centres, got {values.shape[0]}")
        if phi not in _KERNELS:
            raise InputError(None, "rbf.phi", f"expected one of {sorted(_KERNELS)}, got {phi!r}")
        n = centres.shape[0]
        if not affine and phi not in _DEFINITE:
            raise InputError(None, "rbf.phi", f"{phi!r} needs the affine part (only "
                                              f"{', '.join(_DEFINITE)} interpolate without one)")
        if affine and n < 4:
            raise InputError(None, "rbf.centres", f"need at least 4 centres to fix the affine term M p + t, got {n}")
        dist = cdist(centres, centres)
        np.fill_diagonal(dist, np.inf)
        i, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
        if dist[i, j] < min_separation_mm:
            raise InputError(
                None, "rbf.centres",
                f"centres {min(i, j)} and {max(i, j)} coincide ({dist[i, j]:.3g} mm apart, "
                f"minimum {min_separation_mm} mm): duplicate feature points make the system singular",
            )
        sv = np.linalg.svd(centres - centres.mean(axis=0), compute_uv=False) if affine else None
        if affine and sv[2] <= 1e-9 * max(sv[0], 1e-300):
            raise InputError(
                None, "rbf.centres",
                f"centres are coplanar or collinear (singular values {sv[0]:.3g}, {sv[1]:.3g}, {sv[2]:.3g} mm): "
                "the affine term M p + t is not determined",
            )
        np.fill_diagonal(dist, 0.0)
        self.phi_name = phi
        self._phi = _KERNELS[phi]
        self.centres = centres
        self.chunk = int(chunk)
        if affine:
            sol = np.linalg.solve(self.system_matrix(dist),
                                  np.vstack([values, np.zeros((4, 3))]))
            self.coeffs, self.affine = sol[:n], sol[n:]
        else:                            # kernels alone: Phi c = u, S(p) = Phi(p) c
            self.coeffs, self.affine = np.linalg.solve(self._phi(dist), values), np.zeros((4, 3))

    def system_matrix(self, dist):
        """The (N+4, N+4) interpolation matrix [[Phi, P], [P^T, 0]] for centre distances dist."""
        n = dist.shape[0]
        P = np.column_stack([self.centres, np.ones(n)])
        A = np.zeros((n + 4, n + 4))
        A[:n, :n] = self._phi(dist)
        A[:n, n:] = P
        A[n:, :n] = P.T
        return A

    def __call__(self, points) -> np.ndarray:
        """S(points). points : (P, 3) float64 mm -> (P, 3) float64, evaluated in chunks."""
        points = _as_points(points, "rbf.points")
        out = np.empty_like(points)
        for start in range(0, points.shape[0], self.chunk):
            p = points[start : start + self.chunk]
            # cdist takes the differences directly: exact r = 0 at a centre (no |p|^2 cancellation)
            out[start : start + self.chunk] = (
                self._phi(cdist(p, self.centres)) @ self.coeffs + p @ self.affine[:3] + self.affine[3]
            )
        return out


def deform_mesh(vertices, src_points, dst_points, *, phi="exp64") -> np.ndarray:
    """Move a mesh so that ``src_points`` go to ``dst_points`` (thesis 4.3).

    vertices : (V, 3) float64 mm; src_points, dst_points : (N, 3) float64 mm (e.g. the generic
    head's markers and the synthesised feature points G_new). Returns (V, 3) float64:
    vertices + S(vertices), with S interpolating dst - src at src.
    """
    src = _as_points(src_points, "rbf.src_points")
    dst = _as_points(dst_points, "rbf.dst_points")
    if dst.shape != src.shape:
        raise InputError(None, "rbf.dst_points", f"expected shape {src.shape} like src_points, got {dst.shape}")
    vertices = _as_points(vertices, "rbf.vertices")
    return vertices + RBFDeformer(src, dst - src, phi=phi)(vertices)


def deform_similar(vertices, src_points, dst_points, reference=None) -> np.ndarray:
    """Move a mesh so that ``src_points`` go to ``dst_points``: a similarity, then the
    interpolation of what is left by gauss16 kernels alone, with no affine part (not in the
    thesis; issue #15).

    The thesis's affine part M p + t is fitted to every marker: a dropped jaw's 25 mm makes it
    stretch the whole head, and the scalp, far from every marker, moves with it. Here, farther
    than about 2σ (32 mm) from every marker the head moves by the similarity alone:

    - ``reference`` None ("sim_gauss16"): the least-squares similarity from src to dst;
    - ``reference`` (N, 3) the same markers on the subject's neutral ("rigid_gauss16"): the
      similarity from src to the neutral (the subject's size and place), then the robust rigid
      motion from the neutral to dst (similarity.robust_rigid). An expression changes no
      head's size, yet the least-squares similarity of spreading markers grows (5 % on a
      dropped jaw, 5 mm at the scalp), and the markers that moved on their own would tilt it.

    vertices (V, 3), src_points, dst_points (N, 3) mm, N >= 3 -> (V, 3) float64.
    """
    src = _as_points(src_points, "rbf.src_points")
    dst = _as_points(dst_points, "rbf.dst_points")
    if dst.shape != src.shape or len(src) < 3:
        raise InputError(None, "rbf.dst_points", f"expected at least 3 points and the shape "
                                                 f"{src.shape} of src_points, got {dst.shape}")
    vertices = _as_points(vertices, "rbf.vertices")
    if reference is None:
        s, R, t = similarity(src, dst)
    else:
        ref = _as_points(reference, "rbf.reference")
        if ref.shape != src.shape:
            raise InputError(None, "rbf.reference", f"expected the shape {src.shape} of "
                                                    f"src_points, got {ref.shape}")
        s, R0, t0 = similarity(src, ref)
        R1, t1 = robust_rigid(ref, dst)
        R, t = R1 @ R0, R1 @ t0 + t1
    placed, centres = s * vertices @ R.T + t, s * src @ R.T + t
    return placed + RBFDeformer(centres, dst - centres, phi="gauss16", affine=False)(placed)


def deform(vertices, src_points, dst_points, how: str = "exp64", reference=None) -> np.ndarray:
    """``deform_mesh`` with the kernel ``how``, or ``deform_similar`` for "sim_gauss16" and
    "rigid_gauss16" (which moves from ``reference``, the markers on the neutral, when given;
    without one, on the neutral itself, it is "sim_gauss16")."""
    if how in _SIMILAR:
        return deform_similar(vertices, src_points, dst_points,
                              reference if how == "rigid_gauss16" else None)
    return deform_mesh(vertices, src_points, dst_points, phi=how)


class MeshDeformer:
    """:func:`deform_mesh` with fixed vertices and sources, precomputed for many destinations.

    In editing (4.3.1) the generic head and its markers stay the same and only the synthesised
    feature points change, and S is linear in the values: S(vertices) = W (dst - src) with
    W = [Phi(vertices, src)  [vertices 1]] A^-1[:, :N], a (V, N) matrix built once. Each call
    is then one (V, N) x (N, 3) product.

    vertices : (V, 3) float64 mm; src_points : (N, 3) float64 mm; ``__call__(dst_points (N, 3))
    -> (V, 3)`` equals ``deform_mesh(vertices, src_points, dst_points)`` to rounding.
    """

    def __init__(self, vertices, src_points, *, phi="exp64"):
        self.vertices = _as_points(vertices, "rbf.vertices")
        self.src = _as_points(src_points, "rbf.src_points")
        rbf = RBFDeformer(self.src, np.zeros_like(self.src), phi=phi)  # validates the centres
        n = self.src.shape[0]
        A_inv = np.linalg.inv(rbf.system_matrix(cdist(self.src, self.src)))[:, :n]
        self.weights = np.empty((self.vertices.shape[0], n))
        for start in range(0, self.vertices.shape[0], rbf.chunk):
            v = self.vertices[start : start + rbf.chunk]
            E = np.column_stack([rbf._phi(cdist(v, self.src)), v, np.ones(len(v))])
            self.weights[start : start + rbf.chunk] = E @ A_inv

    def __call__(self, dst_points) -> np.ndarray:
        dst = _as_points(dst_points, "rbf.dst_points")
        if dst.shape != self.src.shape:
            raise InputError(None, "rbf.dst_points",
                             f"expected shape {self.src.shape} like src_points, got {dst.shape}")
        return self.vertices + self.weights @ (dst - self.src)
