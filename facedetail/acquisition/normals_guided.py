"""Normal recovery guided by the coarse geometry: methods "coarse_guided", "coarse_guided_cone",
"coarse_guided_reshade" and "coarse_guided_depth".

The thesis (Eq. (1)-(2), :mod:`facedetail.acquisition.normals_thesis`) takes the tilt of every
normal from the image gradient, which puts convex shapes on the wrong side of the light, and its
C = (I - I_min)/(I_max - I_min) assumes a uniform albedo and light. Here the coarse geometry (the
generic head deformed to the markers) supplies what a single image cannot:

1. the *low frequencies*: the albedo x light scale is a low-pass (normalised Gaussian, sigma
   ``albedo_sigma_px``) of ``I / max(n_coarse·L + ambient, eps)``; it absorbs a non-uniform albedo,
   the light's fall-off and its unknown intensity. The shading is then ``c = I / scale - ambient``
   (an estimate of ``n·L``) and only its detail differs from the coarse shading;
2. the *side*: the detail tilts the normal away from the coarse one, never across the light.

Two solvers turn the shading into normals:

- "coarse_guided" (``solver="sfs"``, default): a detail height field h (camera z, pixel units)
  on top of the coarse surface, whose normals are ``(p0 + h_x, q0 + h_y, -1)`` normalised with
  ``(p0, q0)`` the coarse slopes, found by Gauss-Newton on the Lambertian shading residual,
  linearised as in Horn's SFS, with a smoothness term on the detail slopes and a weak screening
  term on h (length ``screen_px``); each step's normal equations are solved by conjugate
  gradients preconditioned with a geometric multigrid V-cycle (:class:`_Multigrid`).
  Integrability lets the shading along the light's tilt direction fix the whole gradient of h;
- "coarse_guided_cone" (``solver="cone"``): per pixel, the unit normal closest to the coarse one
  with ``n·L = c`` (it keeps the coarse normal's azimuth about L). Fast, but it cannot see detail
  that tilts the normal about L, and noise near n ≈ L is amplified;
- "coarse_guided_reshade" (``reshade=1``): "coarse_guided", then step 1 again with the recovered
  normals in place of the coarse ones, and the height field solved again. The first low-pass
  of ``I / (n_coarse·L)`` dips over a groove the coarse surface lacks, and that dip takes part
  of the wrinkle's contrast away from the shading; the recovered normals explain the groove;
- "coarse_guided_depth" (``depth=``, ``depth_weight``): "coarse_guided_reshade" with measured
  heights of the surface over the coarse one (the dense stereo's) as a weak data term on h.

Frames as in :mod:`facedetail.acquisition.normals_thesis`: camera frame, x right, y down, z
forward, L towards the light, camera-facing normals with negative z. Orthographic approximation
for the local detail (slopes per pixel); the coarse normals carry the true perspective geometry.

``valid`` is the mask, restricted to pixels with a camera-facing coarse normal, a light on the
camera side and a lit coarse surface (``n_coarse·L > min_cos``, not in attached shadow).
"""

from __future__ import annotations

from itertools import pairwise

import cv2
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from facedetail.acquisition.normals_thesis import check_shading_inputs
from facedetail.errors import InputError
from facedetail.geometry.vectors import lengths


def _check_coarse(coarse_normals, shape):
    n0 = np.asarray(coarse_normals, np.float64)
    if n0.shape != shape + (3,):
        raise InputError(None, "coarse_normals", f"expected {shape + (3,)} camera-frame unit "
                                                 f"normals, got {n0.shape}")
    length = lengths(n0)
    ok = np.all(np.isfinite(n0), axis=2) & (length > 1e-6)
    n0 = np.where(ok[..., None], n0 / np.where(ok, length, 1.0)[..., None], 0.0)
    return n0, ok & (n0[..., 2] < -0.05)


def normalized_blur(values: np.ndarray, weight: np.ndarray, sigma_px: float):
    """Gaussian low-pass of ``values`` (H, W) using only pixels with weight > 0.

    Returns (blurred (H, W) float64, support (H, W) float64: the blurred weight)."""
    k = int(2 * np.ceil(3 * sigma_px) + 1)
    g = lambda a: cv2.GaussianBlur(a, (k, k), sigma_px, borderType=cv2.BORDER_CONSTANT)  # noqa: E731
    w = weight.astype(np.float64)
    num, den = g(values * w), g(w)
    return num / np.maximum(den, 1e-12), den


def estimate_shading(I, L, n0, domain, *, albedo_sigma_px: float, ambient: float = 0.0,
                     min_cos: float = 0.15):
    """Shading ``c ≈ n·L`` from the image, with the albedo x light scale taken from the coarse
    normals' low frequencies.

    I : (H, W) float64 intensity; L : (H, W, 3) unit; n0 : (H, W, 3) coarse unit normals;
    domain : (H, W) bool -> c : (H, W) float64, scale : (H, W) float64 (albedo x light),
    lit : (H, W) bool (coarse surface lit: n0·L > min_cos).
    """
    s0 = np.sum(n0 * L, axis=2)
    lit = domain & (s0 > min_cos)
    if not lit.any():
        raise InputError(None, "light_dir", "no pixel of the coarse surface faces the light")
    ratio = np.where(lit, I / np.maximum(s0 + ambient, 1e-6), 0.0)
    scale, support = normalized_blur(ratio, lit, albedo_sigma_px)
    lit &= (support > 1e-3) & (scale > 0)     # a black neighbourhood tells nothing
    if not lit.any():
        raise InputError(None, "image", "image is black wherever the coarse surface is lit")
    c = np.where(domain, I / np.maximum(scale, 1e-12) - ambient, 0.0)
    return c, scale, lit


def _cone(c, L, n0):
    """The unit normal closest to n0 with n·L = c (c clipped to [0, 1]), per pixel."""
    c = np.clip(c, 0.0, 1.0)[..., None]
    t = n0 - np.sum(n0 * L, axis=2, keepdims=True) * L
    tn = np.linalg.norm(t, axis=2, keepdims=True)
    t = np.where(tn > 1e-9, t / np.maximum(tn, 1e-300), 0.0)
    n = c * L + np.sqrt(1.0 - c ** 2) * t
    n = np.where(tn > 1e-9, n, n0)          # n0 = L: the azimuth is undefined, keep n0
    # outside the coarse surface n0 = 0 (and the pixel is invalid): leave 0, never NaN
    return n / np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-12)


def _numbering(mask):
    """Unknown numbers of a mask's pixels, colour by colour.

    mask : (H, W) bool -> idx : (H, W) int64 (-1 outside the mask), bounds : (10,) int64: colour
    k = (row % 3) * 3 + column % 3 holds the unknowns bounds[k]:bounds[k + 1]. Two pixels of one
    colour are 3 rows or 3 columns apart at least, so no stencil within 5 x 5 pixels couples
    them."""
    i, j = np.nonzero(mask)
    colour = (i % 3) * 3 + j % 3
    order = np.argsort(colour, kind="stable")
    idx = np.full(mask.shape, -1, np.int64)
    idx[i[order], j[order]] = np.arange(len(i))
    return idx, np.searchsorted(colour[order], np.arange(10))


def _operators(idx):
    """Sparse difference operators on the domain pixels (N unknowns, numbered by idx (H, W), -1
    outside the domain).

    Returns Gx, Gy (N, N): central differences (one-sided at the domain's edge, 0 if isolated);
    D (E, N): forward differences over every pair of adjacent domain pixels."""
    H, W = idx.shape
    domain = idx >= 0
    N = int(domain.sum())

    def along(axis):
        pad = np.pad(idx, 1, constant_values=-1)
        sl = lambda d: pad[tuple(slice(1 + d * (a == axis), 1 + d * (a == axis) + n)  # noqa: E731
                                 for a, n in enumerate((H, W)))]
        prev, nxt = sl(-1)[domain], sl(1)[domain]
        me = idx[domain]
        both, only_n, only_p = (prev >= 0) & (nxt >= 0), (nxt >= 0) & (prev < 0), \
            (prev >= 0) & (nxt < 0)
        rows = np.concatenate([me[both], me[both], me[only_n], me[only_n], me[only_p], me[only_p]])
        cols = np.concatenate([nxt[both], prev[both], nxt[only_n], me[only_n], me[only_p],
                               prev[only_p]])
        vals = np.concatenate([np.full(both.sum(), 0.5), np.full(both.sum(), -0.5),
                               np.ones(only_n.sum()), -np.ones(only_n.sum()),
                               np.ones(only_p.sum()), -np.ones(only_p.sum())])
        G = sp.csr_matrix((vals, (rows, cols)), shape=(N, N))
        e = nxt >= 0
        k = int(e.sum())
        D = sp.csr_matrix((np.r_[np.ones(k), -np.ones(k)],
                           (np.r_[np.arange(k), np.arange(k)], np.r_[nxt[e], me[e]])),
                          shape=(k, N))
        return G, D

    Gx, Dx = along(1)
    Gy, Dy = along(0)
    return Gx, Gy, sp.vstack([Dx, Dy]).tocsr()


def _scale_rows(M, s):
    """diag(s) @ M for M (N, K) CSR and s (N,): the same products, without a sparse matrix
    product."""
    out = M.copy()
    out.data *= np.repeat(s, np.diff(M.indptr))
    return out


def _dot(a, b) -> float:
    # einsum, not BLAS: a multi-threaded BLAS dot stalls badly on busy shared cores.
    return float(np.einsum("i,i->", a, b))


def conjugate_gradient(A, b, precondition, *, rtol: float, maxiter: int) -> np.ndarray:
    """Preconditioned conjugate gradients for a symmetric positive definite sparse A.

    A : (N, N) sparse; b : (N,); precondition : r (N,) -> z (N,), a symmetric positive definite
    approximation of A^-1 (e.g. ``lambda r: r / A.diagonal()``) -> x : (N,), stopping at
    ``|A x - b| <= rtol |b|`` or after ``maxiter`` iterations."""
    x = np.zeros_like(b)
    r = b.copy()
    z = precondition(r)
    d = z.copy()
    rz = _dot(r, z)
    stop = (rtol * np.sqrt(_dot(b, b))) ** 2
    for _ in range(maxiter):
        if _dot(r, r) <= stop:
            break
        Ad = A @ d
        alpha = rz / _dot(d, Ad)
        x += alpha * d
        r -= alpha * Ad
        z = precondition(r)
        rz, rz_old = _dot(r, z), rz
        d = z + (rz / rz_old) * d
    return x


def _prolongation(idx, coarse_idx):
    """Bilinear interpolation from coarse nodes to fine pixels.

    idx : (H, W) fine numbering (-1 outside); coarse_idx : (ceil(H/2), ceil(W/2)) numbering of the
    nodes, the fine pixels at even (row, column) -> P : (n_fine, n_coarse) CSR. Each row is
    renormalised over the nodes that exist (empty where none does); each node keeps its own pixel
    with weight 1, so P has full column rank."""
    pad = np.pad(coarse_idx, ((0, 1), (0, 1)), constant_values=-1)
    i, j = np.nonzero(idx >= 0)
    rows, cols = [], []
    for di in (0, 1):           # (i + di) // 2 is i/2 twice for even i, both neighbours for odd
        for dj in (0, 1):
            c = pad[(i + di) // 2, (j + dj) // 2]
            rows.append(idx[i, j][c >= 0])
            cols.append(c[c >= 0])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    P = sp.csr_matrix((np.ones(len(rows)), (rows, cols)),
                      shape=(len(i), int(coarse_idx.max(initial=-1)) + 1))
    weight = np.asarray(P.sum(axis=1)).ravel()
    return _scale_rows(P, 1.0 / np.maximum(weight, 1.0))


class _Multigrid:
    """Geometric multigrid V-cycle on a pixel domain, to precondition CG on symmetric positive
    definite systems whose stencils fit in 5 x 5 pixels (the normal equations here).

    Each level halves the grid: its nodes are the finer level's pixels at even (row, column), fine
    values are their bilinear interpolation P (:func:`_prolongation`), coarse operators are the
    Galerkin products P^T A P (their stencils stay within 5 x 5 nodes); levels stop at
    ``coarsest`` unknowns, which are solved directly. Smoothing is multicolour Gauss-Seidel
    (colours of :func:`_numbering`): ``sweeps`` forward sweeps before the coarse correction and as
    many backward after, so that the V-cycle is symmetric positive definite. It runs in float32:
    it only preconditions, CG's residuals stay float64.

    domain : (H, W) bool. ``idx`` (H, W) is the numbering the systems must use."""

    def __init__(self, domain, *, coarsest: int = 500, sweeps: int = 2):
        self.sweeps = sweeps
        self.idx, bounds = _numbering(domain)
        self.levels = []                  # P, P^T (float32), colour bounds per coarsening
        idx = self.idx
        while idx.max() + 1 > coarsest:
            coarse, coarse_bounds = _numbering(idx[::2, ::2] >= 0)
            if coarse.max() < 0:
                break
            P = _prolongation(idx, coarse).astype(np.float32)
            self.levels.append((P, P.T.tocsr(), bounds))
            idx, bounds = coarse, coarse_bounds

    def preconditioner(self, A) -> _VCycle:
        """The V-cycle for A : (N, N) CSR (numbered by ``idx``), as a function r (N,) -> z (N,)."""
        ops = []
        A = A.astype(np.float32)
        for P32, R32, bounds in self.levels:
            diag = A.diagonal()
            inv_diag = (1.0 / np.where(diag > 0, diag, 1.0)).astype(np.float32)
            colours = [(s, e, A[s:e], inv_diag[s:e]) for s, e in pairwise(bounds) if e > s]
            ops.append((A, P32, R32, colours))
            A = (R32 @ (A @ P32)).tocsr()         # float32 too: it only preconditions
        A = A.astype(np.float64)
        # a relative 1e-10 shift keeps a semi-definite A (no regulariser) factorisable
        coarse = spla.splu((A + 1e-10 * A.diagonal().max() * sp.identity(A.shape[0])).tocsc())
        return _VCycle(ops, coarse, self.sweeps)


class _VCycle:
    """One multigrid V-cycle, r (N,) -> z (N,) (see :class:`_Multigrid`). A plain object, not a
    recursive closure: a closure that refers to itself is a reference cycle, and its matrices
    (~150 MB at 1024²) would wait for Python's cyclic garbage collector."""

    def __init__(self, ops, coarse, sweeps: int):
        self.ops, self.coarse, self.sweeps = ops, coarse, sweeps

    @staticmethod
    def _smooth(colours, r, x):
        for s, e, A_rows, inv_diag in colours:
            x[s:e] += inv_diag * (r[s:e] - A_rows @ x)

    def _cycle(self, r, level):
        if level == len(self.ops):
            return self.coarse.solve(r.astype(np.float64)).astype(np.float32)
        A, P, R, colours = self.ops[level]
        x = np.zeros_like(r)
        for _ in range(self.sweeps):
            self._smooth(colours, r, x)
        x += P @ self._cycle(R @ (r - A @ x), level + 1)
        for _ in range(self.sweeps):
            self._smooth(colours[::-1], r, x)
        return x

    def __call__(self, r):                # scaled to 1 first: float32 neither under- nor overflows
        scale = np.abs(r).max() or 1.0
        return self._cycle((r / scale).astype(np.float32), 0).astype(np.float64) * scale


def _integrated_sfs(c, L, n0, domain, weight, *, smoothness, screen_px, iterations, rtol,
                    depth=None, depth_weight=0.0):
    """Gauss-Newton on sum w (R(p0 + h_x, q0 + h_y) - c)^2 + smoothness |D h|^2 + screen |h|^2
    (+ depth_weight sum (h - depth)^2 over the pixels where ``depth`` is finite).

    c, weight : (H, W); L, n0 : (H, W, 3); domain : (H, W) bool; depth : (H, W) measured detail
    heights (camera z, pixel units, over the coarse surface; NaN where none) or None -> normals
    (H, W, 3) float64 of the detail height field h on the domain (0 elsewhere). Each step's
    normal equations are solved to ``rtol`` by multigrid-preconditioned CG."""
    mg = _Multigrid(domain)
    Gx, Gy, D = _operators(mg.idx)
    N = Gx.shape[0]
    pix = np.empty(N, np.int64)
    pix[mg.idx[domain]] = np.flatnonzero(domain)       # unknown -> flat pixel index
    nz = np.minimum(n0[..., 2], -1e-3)
    cap = 10.0                                   # slopes beyond ~84 degrees are clipped
    p0 = np.clip(-n0[..., 0] / nz, -cap, cap).ravel()[pix]
    q0 = np.clip(-n0[..., 1] / nz, -cap, cap).ravel()[pix]
    lx, ly, lz = L.reshape(-1, 3)[pix].T
    cd, w = c.ravel()[pix], weight.ravel()[pix].astype(np.float64)
    reg = smoothness * (D.T @ D) + (smoothness / screen_px ** 2) * sp.identity(N, format="csr")
    pull = np.zeros(N)                           # depth_weight * depth where it is measured
    if depth is not None and depth_weight > 0:
        t = np.asarray(depth, np.float64).ravel()[pix]
        measured = np.isfinite(t)
        reg = reg + sp.diags(np.where(measured, depth_weight, 0.0), format="csr")
        pull = depth_weight * np.where(measured, t, 0.0)
    cd = np.minimum(cd, 1.0)                     # n·L cannot exceed 1

    def residual(h):                 # the objective less its constant depth_weight sum depth^2
        p, q = p0 + Gx @ h, q0 + Gy @ h
        s = np.sqrt(1.0 + p ** 2 + q ** 2)
        R = (p * lx + q * ly - lz) / s
        return p, q, s, R, float(np.sum(w * (R - cd) ** 2)) + _dot(h, reg @ h) - 2 * _dot(h, pull)

    h = np.zeros(N)
    p, q, s, R, F = residual(h)
    for _ in range(iterations):
        Rp, Rq = lx / s - R * p / s ** 2, ly / s - R * q / s ** 2
        J = _scale_rows(Gx, Rp) + _scale_rows(Gy, Rq)
        Jt = J.T.tocsr()
        A = Jt @ _scale_rows(J, w) + reg
        b = -(Jt @ (w * (R - cd))) - reg @ h + pull
        dh = conjugate_gradient(A, b, mg.preconditioner(A), rtol=rtol, maxiter=2000)
        step = 1.0
        while step > 1e-3:                       # backtrack until the objective decreases
            trial = residual(h + step * dh)
            if trial[4] < F:
                break
            step *= 0.5
        else:
            break
        h = h + step * dh
        p, q, s, R, F = trial
    n = np.zeros(domain.shape + (3,))
    n.reshape(-1, 3)[pix] = np.stack([p, q, -np.ones_like(p)], axis=1) / s[:, None]
    return n


def depth_detail_px(depth_mm, coarse_depth_mm, focal_px: float) -> np.ndarray:
    """Measured heights over the coarse surface in the units of the shading solve's height field.

    depth_mm : (H, W) measured z-depths (0 or non-finite where none); coarse_depth_mm : (H, W) the
    coarse surface's z-depths in the same camera (0 where it is not seen); focal_px : the camera's
    focal length in pixels -> (H, W) float64 ``(depth - coarse) * focal / coarse``: camera z in
    pixel units (the orthographic approximation of the local detail), NaN where either is
    missing."""
    z, zc = np.asarray(depth_mm, np.float64), np.asarray(coarse_depth_mm, np.float64)
    if z.shape != zc.shape:
        raise InputError(None, "depth", f"expected {zc.shape} like the coarse depths, "
                                        f"got {z.shape}")
    ok = np.isfinite(z) & (z > 0) & np.isfinite(zc) & (zc > 0)
    return np.where(ok, (z - zc) * focal_px / np.where(ok, zc, 1.0), np.nan)


def recover_normals_guided(image, light_dir, mask, coarse_normals, *, solver: str = "sfs",
                           albedo_sigma_px: float = 8.0, ambient: float = 0.0,
                           min_cos: float = 0.15, smoothness: float = 0.003,
                           screen_px: float | None = None, iterations: int = 3,
                           rtol: float = 1e-3, reshade: int = 0, depth=None,
                           depth_weight: float = 0.0):
    """Detail normals from one image, guided by the coarse geometry's normals.

    image : (H, W, 3) float32 linear RGB; light_dir : (3,) or (H, W, 3) unit vectors towards the
    light, camera frame; mask : (H, W) bool; coarse_normals : (H, W, 3) camera-frame unit normals
    of the coarse geometry;
    solver : "sfs" (integrable height-field detail) or "cone" (per pixel);
    albedo_sigma_px : scale of the albedo x light low-pass (larger than the wrinkles, smaller than
        the albedo's and the coarse error's variation); ambient : ambient / direct irradiance
        ratio of the image model ``I = albedo (E n·L + A)``; min_cos : coarse shading below this is
        treated as unlit; smoothness : weight of the detail-slope regulariser (shading units²
        per slope²); screen_px : length beyond which detail heights are pulled back to the coarse
        surface (default albedo_sigma_px); iterations : Gauss-Newton steps; rtol : relative
        residual at which each step's (multigrid-preconditioned) CG stops (1e-3: on the default
        preset's faces the error against the truth is the same to 0.001 degrees as at 1e-4,
        in 44 % less time);
    reshade : times the albedo x light scale is estimated again from the recovered normals'
        shading and the detail solved again ("sfs" only). The first scale is a low-pass of
        ``I / (n_coarse·L)``: where the coarse surface lacks a wrinkle, the groove's dark shading
        pulls that low-pass down and part of the wrinkle's contrast goes into the albedo. The
        recovered normals explain the groove, so the next scale keeps its contrast for the
        shading. It helps where the coarse surface is close (the stereo head); far from it, or
        where a smooth albedo gradient was taken for shape, it reinforces the first pass's error
        (tests/test_normals_guided.py);
    depth : (H, W) measured heights of the surface over the coarse one (camera z in pixel units,
        positive away from the camera; NaN where none: see :func:`depth_detail_px`), e.g. from
        dense stereo; depth_weight : the weight of ``sum (h - depth)^2`` beside the shading
        residual ("sfs" only; 0: not used). The stereo's heights are noisy but have no sign
        ambiguity and no albedo in them: with them the solve can take the albedo x light scale
        from a wider low-pass and smooth less (method ``stereo_coarse_guided_depth``).
    Returns normals : (H, W, 3) float32 unit camera-frame (0 outside the mask); valid : (H, W) bool.
    """
    if solver not in ("sfs", "cone"):
        raise InputError(None, "solver", f"expected 'sfs' or 'cone', got {solver!r}")
    if isinstance(reshade, bool) or not isinstance(reshade, int) or reshade < 0:
        raise InputError(None, "reshade", f"expected an integer >= 0, got {reshade!r}")
    I, L, mask = check_shading_inputs(image, light_dir, mask)
    L = np.broadcast_to(L, mask.shape + (3,))
    n0, n0_ok = _check_coarse(coarse_normals, mask.shape)
    domain = mask & n0_ok & (L[..., 2] < 0)
    if not domain.any():
        raise InputError(None, "coarse_normals", "no masked pixel has a camera-facing coarse "
                                                 "normal")
    if depth is not None and np.shape(depth) != mask.shape:
        raise InputError(None, "depth", f"expected {mask.shape} like the image, "
                                        f"got {np.shape(depth)}")
    c, _, lit = estimate_shading(I, L, n0, domain, albedo_sigma_px=albedo_sigma_px,
                                 ambient=ambient, min_cos=min_cos)
    if solver == "cone":
        n = _cone(c, L, n0)
    else:
        screen = albedo_sigma_px if screen_px is None else screen_px
        for k in range(reshade + 1):
            if k:                             # the scale again, from the recovered shading
                c, _, lit = estimate_shading(I, L, np.where(domain[..., None], n, n0), domain,
                                             albedo_sigma_px=albedo_sigma_px, ambient=ambient,
                                             min_cos=min_cos)
            weight = lit & (c > 0.02)         # attached shadow carries no shading information
            n = _integrated_sfs(c, L, n0, domain, weight, smoothness=smoothness,
                                screen_px=screen, iterations=iterations, rtol=rtol,
                                depth=depth, depth_weight=depth_weight)
    n = np.where(domain[..., None], n, np.where(mask[..., None], n0, 0.0))
    return n.astype(np.float32), lit
