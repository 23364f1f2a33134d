"""Blend weights of a target feature-point set over the prototypes (thesis 4.1).

The thesis projects the user's feature points ``G^N`` onto the convex hull of the prototypes'
feature points ``G_i^S``::

    minimise  ||G^N - sum_i w_i G_i^S||^2   subject to  sum_i w_i = 1,  w_i >= 0      # 4.1

and solves it "by the active set strategy" (its Fig. 16). :func:`blend_weights_active_set` is
that method, written out (a primal active-set method for a convex QP); the optional terms
``reg * ||w||^2`` and ``temporal * ||w - w_prev||^2`` (sequences,
:mod:`facedetail.synthesis.temporal`) keep the same form.

Degenerate problems. With m = 20 prototypes and d = 3 x (markers of a region) < m the Hessian
``Q = G^T G`` is rank deficient in the usual case, and duplicate prototypes make it so even when
d >= m. The method stays well defined because every KKT solve is for the *step* ``p`` from the
current feasible point, not for the new point, and the step's Hessian gets a tiny Tikhonov
term ``eps = 1e-12 * max(diag Q)`` (``ridge`` keyword)::

    [Q_FF + eps I   1] [ p_F ]   [ -(Q w - b)_F ]
    [    1^T        0] [ -nu ] = [       0      ]

This is a proximal step: it changes how far one step goes along (near-)null directions of Q, not
the point the iteration converges to, and it gives p = 0 exactly when the free-set subproblem is
already solved (then the right-hand side is a multiple of 1). Among equally good weights (e.g.
two identical prototypes) the step keeps the symmetric, least-norm split of the current point.
Optimality is decided on the *un-regularised* gradient, so the returned weights satisfy the KKT
conditions of the problem as posed. G and g are centred on the mean prototype first (the fit
term does not change on the simplex), which keeps G^T G well scaled for marker positions in mm.

Start: the best single prototype, so the free set grows one weight at a time. An edit outside
the hull (the usual case) then takes 3-7 iterations at m = 20, d = 15-18; a target deep inside
about one per prototype in the mixture (~25). Pass ``w0`` (the previous edit's or frame's
weights) to warm-start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

from facedetail.errors import InputError

_FIELD = "blend_weights"


@dataclass
class BlendResult:
    """w (m,) float64 on the simplex; iterations (KKT solves + multiplier checks); active (k,) int64
    indices with w_i = 0 held by the working set at the end; residual = ||g - G w|| (the fit term
    alone, same units as G); objective = the full objective including reg / temporal terms;
    multipliers (m,) float64 = the KKT multipliers of w_i >= 0 (0 on the free set);
    converged False only if ``max_iter`` ran out (then w is feasible but not certified optimal)."""

    w: np.ndarray
    iterations: int
    active: np.ndarray
    residual: float
    objective: float
    multipliers: np.ndarray
    converged: bool = True


def _check_problem(G, g, w_prev, temporal, reg):
    G = np.asarray(G, dtype=np.float64)
    g = np.asarray(g, dtype=np.float64)
    if G.ndim != 2 or G.shape[1] < 1 or G.shape[0] < 1:
        raise InputError(None, f"{_FIELD}.G", f"expected (d, m) prototype columns, got shape {G.shape}")
    if g.shape != (G.shape[0],):
        raise InputError(None, f"{_FIELD}.g", f"expected ({G.shape[0]},) to match G {G.shape}, got {g.shape}")
    if not (np.isfinite(G).all() and np.isfinite(g).all()):
        raise InputError(None, f"{_FIELD}.G/g", "contains NaN or infinity")
    if not (reg >= 0 and temporal >= 0 and np.isfinite(reg) and np.isfinite(temporal)):
        raise InputError(None, f"{_FIELD}.reg/temporal", f"expected finite >= 0, got {reg}, {temporal}")
    if temporal > 0:
        if w_prev is None:
            raise InputError(None, f"{_FIELD}.w_prev", "temporal > 0 needs the previous weights")
        w_prev = np.asarray(w_prev, dtype=np.float64)
        if w_prev.shape != (G.shape[1],) or not np.isfinite(w_prev).all():
            raise InputError(None, f"{_FIELD}.w_prev", f"expected finite ({G.shape[1]},), got {w_prev.shape}")
    return G, g, w_prev


def _start_point(Q, b, w0, m):
    """A feasible start: w0 clipped to >= 0 and renormalised, else the best single prototype."""
    if w0 is not None:
        w = np.asarray(w0, dtype=np.float64).copy()
        if w.shape != (m,) or not np.isfinite(w).all():
            raise InputError(None, f"{_FIELD}.w0", f"expected finite ({m},), got {w.shape}")
        w[w < 0] = 0.0
        total = w.sum()
        if total > 0:
            return w / total
    w = np.zeros(m)
    w[int(np.argmin(np.diag(Q) - 2.0 * b))] = 1.0  # objective at each vertex e_i, up to a constant
    return w


def solve_simplex_qp(Q, b, *, w0=None, ridge=None, max_iter=None, tol=None):
    """Primal active-set method for  min w^T Q w - 2 b^T w  s.t. sum w = 1, w >= 0  (Q PSD).

    Q : (m, m) float64 symmetric PSD; b : (m,) float64. Returns (w (m,), iterations, free (m,)
    bool, multipliers (m,), converged). The building block of :func:`blend_weights_active_set`,
    exposed for callers that precompute Q (many targets against the same prototypes).

    Written for small m (tens): each iteration is about twenty NumPy calls and one LAPACK
    ``dgesv`` on the bordered KKT matrix of the free set (see the module docstring); no SciPy
    optimiser overhead. An iteration is one KKT solve (and step) or one multiplier check.
    """
    m = Q.shape[0]
    diag = np.diag(Q)
    scale = max(float(np.abs(diag).max()), float(np.abs(b).max()), 1e-300)
    eps = 1e-12 * max(float(diag.max()), 1e-300) if ridge is None else float(ridge)
    tol_lambda = 1e-11 * scale if tol is None else float(tol)
    max_iter = 10 * m + 50 if max_iter is None else int(max_iter)
    # Bordered matrices over the m weights plus the multiplier nu of sum w = 1 (index m).
    K_all = np.zeros((m + 1, m + 1))
    K_all[:m, :m] = Q
    K_all[np.arange(m), np.arange(m)] += eps
    K_all[:m, m] = K_all[m, :m] = 1.0
    Q_ext = np.zeros((m + 1, m + 1))
    Q_ext[:m, :m] = Q
    b_ext = np.zeros(m + 1)
    b_ext[:m] = b
    w = np.zeros(m + 1)
    w[:m] = _start_point(Q, b, w0, m)
    free = np.zeros(m + 1, bool)
    free[:m] = w[:m] > 0
    free[m] = True  # the border row/column is always in the system
    stuck = np.zeros(m + 1, bool)  # released constraints whose step came back blocked at alpha = 0
    stuck[m] = True
    released = -1
    lam = np.zeros(m + 1)
    for it in range(1, max_iter + 1):
        idx = free.nonzero()[0]
        n = idx.size - 1
        if n > 1 and released != -2:
            r = b_ext - Q_ext @ w  # minus half the gradient; r[m] = 0
            _, _, x, info = _dgesv(K_all[idx[:, None], idx], r[idx])
            if info != 0:  # singular even with the ridge (only if ridge=0 was asked for)
                x = np.linalg.lstsq(K_all[idx[:, None], idx], r[idx], rcond=None)[0]
            p = x[:n]
            F = idx[:n]
            neg = p < 0
            if neg.any():
                Fn = F[neg]
                ratios = w[Fn] / -p[neg]
                k = int(ratios.argmin())
                if ratios[k] < 1.0:  # step to the blocking constraint, add it to the working set
                    alpha, block = float(ratios[k]), int(Fn[k])
                    if alpha > 0.0:
                        stuck[:m] = False
                    w[F] += alpha * p
                    np.maximum(w, 0.0, out=w)
                    w[block] = 0.0
                    free[block] = False
                    if alpha == 0.0 and block == released:  # degenerate: its multiplier was
                        stuck[block] = True  # zero to rounding; do not release it again now
                        released = -2  # skip the solve: the point did not move
                    else:
                        released = -1
                    continue
            w[F] += p  # full step: the free-set subproblem is solved
            np.maximum(w, 0.0, out=w)
        # KKT: grad_i - nu - lambda_i = 0 with lambda = 0 on the free set.  # 4.1, Fig. 16
        lam = Q_ext @ w - b_ext  # half the gradient
        lam -= lam[idx[:-1]].mean()
        lam[free] = 0.0
        lam[stuck] = 0.0
        j = int(lam.argmin())
        if lam[j] >= -tol_lambda:
            w = w[:m] / w[:m].sum()
            return w, it, free[:m].copy(), 2.0 * lam[:m], True
        free[j] = True  # drop the most negative multiplier from the working set
        released = j
    return w[:m] / w[:m].sum(), max_iter, free[:m].copy(), 2.0 * lam[:m], False


def _objective(G, g, w, reg, temporal, w_prev):
    """||g - G w||^2 + reg ||w||^2 + temporal ||w - w_prev||^2, without the cancellation of the
    expanded quadratic form."""
    f = float(np.sum((g - G @ w) ** 2))
    if reg:
        f += reg * float(w @ w)
    if temporal:
        f += temporal * float(np.sum((w - w_prev) ** 2))
    return f


def _quadratic_terms(G, g, reg, temporal, w_prev):
    """Q (m, m), b (m,) with objective = w^T Q w - 2 b^T w + const."""
    m = G.shape[1]
    centre = G.mean(axis=1)  # sum w = 1 makes the fit term shift invariant: centre for accuracy
    G = G - centre[:, None]
    g = g - centre
    Q = G.T @ G
    b = G.T @ g
    if reg or temporal:
        Q = Q + (reg + temporal) * np.eye(m)
    if temporal:
        b = b + temporal * w_prev
    return Q, b


def blend_weights_active_set(G, g, *, w0=None, reg=0.0, w_prev=None, temporal=0.0,
                             ridge=None, max_iter=None) -> BlendResult:
    """Thesis 4.1 blend weights by a primal active-set method.

    G : (d, m) float64, prototype feature vectors G_i^S as columns (e.g. stacked marker xyz, mm);
    g : (d,) float64, the target G^N. Minimises ||g - G w||^2 + reg ||w||^2
    + temporal ||w - w_prev||^2 subject to sum w = 1, w >= 0.  # 4.1 objective and constraints
    w0 : (m,) optional warm start (clipped to the simplex); default: w_prev if given, else the best
    single prototype. ridge: the step's Tikhonov term (default 1e-12 max diag Q, see module doc).
    Returns a :class:`BlendResult`.
    """
    G, g, w_prev = _check_problem(G, g, w_prev, temporal, reg)
    Q, b = _quadratic_terms(G, g, reg, temporal, w_prev)
    if w0 is None and w_prev is not None:
        w0 = w_prev
    w, iterations, free, lam, converged = solve_simplex_qp(Q, b, w0=w0, ridge=ridge, max_iter=max_iter)
    return BlendResult(
        w=w,
        iterations=iterations,
        active=np.flatnonzero(~free).astype(np.int64),
        residual=float(np.linalg.norm(g - G @ w)),
        objective=_objective(G, g, w, reg, temporal, w_prev),
        multipliers=lam,
        converged=converged,
    )


def blend_weights_reference(G, g, *, reg=0.0, w_prev=None, temporal=0.0, ftol=1e-16) -> BlendResult:
    """The same problem by an established solver: SciPy's SLSQP (scipy.optimize.minimize), tight
    tolerances (``ftol`` on the objective scaled to O(1); SciPy's default is 1e-6), analytic
    gradient, started at the uniform weights. For tests and benchmarks.

    ``converged`` also counts SLSQP's exit mode 8 ("positive directional derivative for
    linesearch"), which with ftol = 1e-16 means no descent is left at machine precision."""
    from scipy.optimize import minimize

    G, g, w_prev = _check_problem(G, g, w_prev, temporal, reg)
    Q, b = _quadratic_terms(G, g, reg, temporal, w_prev)
    m = G.shape[1]
    s = max(float(np.max(np.abs(np.diag(Q)))), 1e-300)  # scale the objective to O(1)
    centre = G.mean(axis=1)  # the same centring as Q, b: objective and gradient must agree off
    Gc, gc = G - centre[:, None], g - centre  # the constraint too (SLSQP steps leave it a little)
    res = minimize(
        lambda w: _objective(Gc, gc, w, reg, temporal, w_prev) / s,
        np.full(m, 1.0 / m),
        jac=lambda w: (2.0 * (Q @ w) - 2.0 * b) / s,
        method="SLSQP",
        bounds=[(0.0, None)] * m,
        constraints=[{"type": "eq", "fun": lambda w: w.sum() - 1.0, "jac": lambda w: np.ones((1, m))}],
        options={"ftol": ftol, "maxiter": 2000},
    )
    w = np.clip(res.x, 0.0, None)
    w /= w.sum()
    return BlendResult(
        w=w,
        iterations=int(res.nit),
        active=np.flatnonzero(w <= 1e-12).astype(np.int64),
        residual=float(np.linalg.norm(g - G @ w)),
        objective=_objective(G, g, w, reg, temporal, w_prev),
        multipliers=np.zeros(m),
        converged=bool(res.success or res.status == 8),  # 8: no descent left at machine precision
    )
