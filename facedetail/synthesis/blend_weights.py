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
weights) to warm-start. Termination, the tie-break and anti-cycling rules, and what
``converged`` certifies: :func:`solve_simplex_qp`.

Solvers. :func:`blend_weights` and :func:`simplex_qp` (what the synthesizer, the editing
constraint and sequences call) take ``solver=``: ``"active_set"`` is the method above, kept as
the tested reference;
``"daqp"`` is DAQP (Arnstrom, Bemporad & Axehill 2022, a dual active-set solver in C, PyPI
``daqp``) behind the same KKT certificate, an uncertified DAQP solve being redone by
``"active_set"``. The default is DAQP (:data:`DEFAULT_SOLVER`), chosen by
``benchmarks/blend_qp.py`` (issue #17: ours <= 2x theirs per solve, else the library): on 300
region-sized problems (n = 5-20 prototypes, d = 9-24, inside / just outside / outside the hull,
seed 0; 2-core machine under other load) the median solve took 478 us with active_set and
105 us with DAQP and its adapter (47 us for the bare DAQP call; p90 917 vs 249 us), 4.6x, so
the target is not met; the objectives agreed to 1.3e-15 relative (5.4e-15 of the problem's
scale), and 1 of the 300 DAQP solves was not certified (redone by active_set). Warm-started
drag steps are closer (171 vs 110 us). Pass ``solver="active_set"`` for the project's own
numbers bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

from facedetail.errors import FaceDetailError, InputError

_FIELD = "blend_weights"


@dataclass
class BlendResult:
    """w (m,) float64 on the simplex; iterations (the solver's: for active_set KKT solves +
    multiplier checks); active (k,) int64 indices with w_i = 0 held by the working set at the
    end; residual = ||g - G w|| (the fit term alone, same units as G); objective = the full
    objective including reg / temporal terms; multipliers (m,) float64 = the KKT multipliers of
    w_i >= 0 (0 on the free set); converged: w passed the KKT certificate (rule (b) of
    :func:`solve_simplex_qp`); False if ``max_iter`` ran out or, at the anti-cycling rule's
    stop, a multiplier fails it (then w is feasible but not certified optimal: callers must
    raise or record it, never use it silently); solver: the method that produced w
    ("active_set", "daqp", "slsqp"); note: why another solver took over, if one did."""

    w: np.ndarray
    iterations: int
    active: np.ndarray
    residual: float
    objective: float
    multipliers: np.ndarray
    converged: bool = True
    solver: str = "active_set"
    note: str = ""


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
    exposed for callers that precompute Q (many targets against the same prototypes). ``tol``:
    the multiplier tolerance (default 1e-11 x max(|diag Q|, |b|)); ``max_iter`` default 10 m + 50.

    Written for small m (tens): each iteration is about twenty NumPy calls and one LAPACK
    ``dgesv`` on the bordered KKT matrix of the free set (see the module docstring); no SciPy
    optimiser overhead. An iteration is one KKT solve (and step) or one multiplier check.

    Rules. W is the working set (weights held at 0), F the free set, q(w) = w^T Q w - 2 b^T w.
    (a) Step: p solves the free-set KKT system (module docstring). If some p_i < 0 blocks before
        a full step, go to the first blocking bound (minimum ratio w_i / -p_i, lowest index on
        ties) and add it to W; otherwise take the full step.
    (b) Certificate, after a full step: the free set must be stationary (the gradient equal on F
        to max(tol, 1e-11 scale); else another step on the same F: a proximal-point iteration)
        and every multiplier lambda_i = (grad_i - nu) / 2 of W must be >= -tol.  # 4.1, Fig. 16
    (c) Release: the most negative multiplier of W (Dantzig's rule; lowest index on ties) leaves
        W, unless it is *tabu*.
    (d) Anti-cycling (tabu rule): a constraint released since the last check at which q fell by
        more than delta = 1e-13 scale (several rounding errors of q) is tabu: not released again
        until q has fallen by delta more. With no non-tabu candidate left the method stops;
        ``converged`` is then True only if the tabu multipliers pass (b) as well.

    Termination. (1) Every step with alpha > 0 strictly decreases q: with K = Q + eps I the step
    satisfies (Qw - b)^T p = -p^T K p (sum p = 0), so q(w + alpha p) - q(w) = -2 alpha p^T K p
    + alpha^2 p^T Q p = -alpha (2 - alpha) p^T Q p - 2 alpha eps ||p||^2 < 0 for p != 0 and
    0 < alpha <= 1 (eps > 0, the default). (2) Between two certificate checks at most m steps
    are taken, each blocked one adding a constraint to W (F shrinks; a step needs |F| >= 2).
    (3) A phase (the iterations between two decreases of q_ref by more than delta) releases each
    constraint at most once by (d): at most m releases, so (m + 1)^2 iterations besides the
    repeated steps of (b); those are proximal-point steps on one face, each decreasing q by (1)
    and converging linearly to the face's minimiser, so finitely many reach the tolerance.
    (4) Each phase lowers q_ref by more than delta, and |q| <= 3 scale on the simplex (w^T Q w
    <= max diag Q for PSD Q), so there are at most 6 scale / delta phases: the method stops,
    in floating point too (the bound is finite, not useful; ``max_iter`` is). In exact arithmetic
    the classical bound holds too (Nocedal & Wright, Numerical Optimization, 2nd ed., Sec. 16.5;
    Fletcher, Practical Methods of Optimization, Sec. 10.3): at a check w minimises q on its face
    {w_W = 0, sum w = 1} (exactly with ridge = 0; to the tolerance of (b) otherwise), so the
    multipliers do not depend on which zero weights are in W; after releasing j with
    lambda_j < 0, every step from that point on a free set F' containing j (F' minus j within the
    stationary F) has lambda_j p_j = (Qw - b)^T p = -p^T K p < 0 (p != 0, else lambda_j = 0),
    i.e. p_j > 0: j never blocks itself, at most |F n {w = 0}| zero-length steps follow, then q
    strictly decreases by (1). The value at a check is then the minimum of q on that face, which
    strictly decreases, so no working set is checked twice: at most 2^m checks. Cycling
    therefore needs rounding: multipliers that are zero to rounding (duplicate prototypes, a
    target on a vertex) released with ``tol`` = 0, then moved by 1e-17 steps; (d) ends it, which
    the old "released and blocked at alpha = 0 by itself" rule alone did not (tests). ``max_iter``
    is the last guard: then ``converged`` is False and w is feasible but not certified.

    On problems without such ties the rule never fires and the iterates are those of the plain
    method bit for bit (checked on the tests' problems and 10^4 random ones against the version
    before it was added).
    """
    m = Q.shape[0]
    diag = np.diag(Q)
    scale = max(float(np.abs(diag).max()), float(np.abs(b).max()), 1e-300)
    eps = 1e-12 * max(float(diag.max()), 1e-300) if ridge is None else float(ridge)
    tol_lambda = 1e-11 * scale if tol is None else float(tol)
    tol_stat = max(tol_lambda, 1e-11 * scale)  # stationarity on the free set, rule (b)
    delta = 1e-13 * scale  # a decrease of q by more than its rounding, rule (d)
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
    tabu = np.zeros(m + 1, bool)  # rule (d): released since q last fell by more than delta
    tabu[m] = True
    q_ref = np.inf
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
                k = int(ratios.argmin())  # rule (a): the first blocking bound, lowest index
                if ratios[k] < 1.0:  # step to the blocking constraint, add it to the working set
                    alpha, block = float(ratios[k]), int(Fn[k])
                    w[F] += alpha * p
                    np.maximum(w, 0.0, out=w)
                    w[block] = 0.0
                    free[block] = False
                    # blocked at alpha = 0 by the constraint just released: the point did not
                    # move and F is a subset of the last checked one, so skip to the check
                    released = -2 if alpha == 0.0 and block == released else -1
                    continue
            w[F] += p  # full step: the free-set subproblem is solved
            np.maximum(w, 0.0, out=w)
        # KKT: grad_i - nu - lambda_i = 0 with lambda = 0 on the free set.  # 4.1, Fig. 16
        lam = Q_ext @ w - b_ext  # half the gradient
        q = float(w @ lam) - float(b_ext @ w)  # w^T Q w - 2 b^T w
        lam -= lam[idx[:-1]].mean()
        if n > 1 and float(np.abs(lam[idx[:-1]]).max()) > tol_stat:
            released = -1  # rule (b): the proximal step fell short of the face minimiser
            continue
        if q < q_ref - delta:  # rule (d): progress, every constraint may be released again
            q_ref = q
            tabu[:m] = False
        lam[free] = 0.0
        cand = np.where(tabu, 0.0, lam) if tabu[:m].any() else lam
        j = int(cand.argmin())  # rule (c): Dantzig, lowest index on ties
        if cand[j] >= -tol_lambda:
            w = w[:m] / w[:m].sum()
            return w, it, free[:m].copy(), 2.0 * lam[:m], bool(lam.min() >= -tol_lambda)
        free[j] = True  # drop the most negative multiplier from the working set
        tabu[j] = True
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


def _kkt_certificate(Q, b, w, free, tol=None):
    """Multipliers (m,) (the convention of :func:`solve_simplex_qp`: the gradient's deviation
    from its mean on the free set, 0 there) and whether w passes rule (b) of
    :func:`solve_simplex_qp`: stationary on ``free`` and no multiplier below -tol. (On Python
    lists: for m of tens that is several times faster than a dozen NumPy reductions.)"""
    grad = (Q @ w - b).tolist()  # half the gradient  # 4.1, Fig. 16: grad_i - nu - lambda_i = 0
    is_free = free.tolist()
    scale = max(max(map(abs, Q.diagonal().tolist())), max(map(abs, b.tolist())), 1e-300)
    tol_lambda = 1e-11 * scale if tol is None else float(tol)
    on_free = [x for x, f in zip(grad, is_free) if f]
    nu = sum(on_free) / len(on_free)
    deviation = max(max(on_free) - nu, nu - min(on_free))  # max |grad_F - nu|
    lam = [0.0 if f else x - nu for x, f in zip(grad, is_free)]
    certified = deviation <= max(tol_lambda, 1e-11 * scale) and min(lam) >= -tol_lambda
    return 2.0 * np.array(lam), bool(certified)


_DAQP_CONSTRAINTS: dict[int, tuple] = {}


def _daqp_constraints(m):
    """DAQP's form of the simplex: bounds 0 <= w_i (< inf) and the row sum w = 1 (sense 5 =
    equality), cached per m (DAQP does not write to them)."""
    if m not in _DAQP_CONSTRAINTS:
        A = np.ones((1, m))
        upper = np.concatenate([np.full(m, np.inf), [1.0]])
        lower = np.concatenate([np.zeros(m), [1.0]])
        sense = np.zeros(m + 1, dtype=np.int32)
        sense[m] = 5
        _DAQP_CONSTRAINTS[m] = (A, upper, lower, sense)
    return _DAQP_CONSTRAINTS[m]


#: DAQP settings: automatic proximal regularisation for the rank-deficient Q of d < m - 1, and a
#: proximal tolerance tight enough for the 1e-9 agreement with :func:`solve_simplex_qp` (DAQP's
#: default leaves up to ~20x that on targets inside the hull; 1e-14 stalls on a few per cent).
DAQP_SETTINGS = {"eps_prox": -1.0, "eta_prox": 1e-12}
#: DAQP weights at or below this fraction of the largest are rounding: set to exactly 0.
ZERO_WEIGHT = 1e-12


def solve_simplex_qp_daqp(Q, b, *, w0=None, max_iter=None, tol=None):
    """The QP of :func:`solve_simplex_qp` by DAQP (Arnstrom, Bemporad & Axehill 2022, a dual
    active-set method in C; PyPI ``daqp``), same arguments and return tuple. ``converged`` is
    DAQP's "optimal" exit flag *and* the same KKT certificate as the project's solver (rule (b)
    of :func:`solve_simplex_qp`), so the two flags mean the same. ``w0`` warm-starts DAQP's
    working set; ``max_iter`` is its iteration limit; iterations are DAQP's."""
    import daqp

    m = Q.shape[0]
    if m == 1:
        return np.ones(1), 0, np.ones(1, bool), np.zeros(1), True
    A, upper, lower, sense = _daqp_constraints(m)
    settings = DAQP_SETTINGS
    if max_iter is not None or w0 is not None:
        settings = dict(settings)
        if max_iter is not None:
            settings["iter_limit"] = int(max_iter)
        if w0 is not None:
            settings["primal_start"] = _start_point(Q, b, w0, m)
    # min 1/2 w^T Q w - b^T w: the same minimiser as w^T Q w - 2 b^T w  # 4.1
    x, _, flag, info = daqp.solve(np.ascontiguousarray(Q), -b, A, upper, lower, sense, **settings)
    if flag != 1 or not math.isfinite(float(x.sum())):
        w = _start_point(Q, b, w0, m)  # feasible, not a solution
        return w, int(info["iterations"]), w > 0, np.zeros(m), False
    w = np.maximum(x, 0.0)
    w[np.asarray(info["lam"])[:m] != 0.0] = 0.0  # DAQP's active bounds hold exactly
    # and so do the degenerate ones (a multiplier of 0, e.g. a target on a prototype): a weight
    # at rounding level is no blend, and the regions' blend skips exact zeros only
    w[w <= ZERO_WEIGHT * w.max()] = 0.0
    w /= w.sum()
    free = w > 0
    lam, certified = _kkt_certificate(Q, b, w, free, tol)
    return w, int(info["iterations"]), free, lam, certified


#: name -> the solver (same arguments and return tuple as :func:`solve_simplex_qp`).
SOLVERS = {"daqp": solve_simplex_qp_daqp, "active_set": solve_simplex_qp}
#: The default, chosen by benchmarks/blend_qp.py (module docstring: the figures).
DEFAULT_SOLVER = "daqp"


class BlendNotConverged(FaceDetailError):
    """A blend-weight QP that did not reach its KKT certificate, where the caller asked for an
    error (``strict``) or had nowhere to record it."""

    exit_code = 5


def simplex_qp(Q, b, *, solver=None, w0=None, max_iter=None):
    """The 4.1 QP by the named solver (default :data:`DEFAULT_SOLVER`) -> (w, iterations, free,
    multipliers, converged, solver used, note). A DAQP solve that is not certified is redone by
    the project's active-set method, warm-started from DAQP's point (the note says so); its own
    ``converged`` is then the result's."""
    name = DEFAULT_SOLVER if solver is None else solver
    if name not in SOLVERS:
        raise InputError(None, f"{_FIELD}.solver", f"expected one of {', '.join(SOLVERS)}, got {name!r}")
    w, iterations, free, lam, converged = SOLVERS[name](Q, b, w0=w0, max_iter=max_iter)
    if converged or name == "active_set":
        return w, iterations, free, lam, converged, name, ""
    w2, it2, free, lam, converged = solve_simplex_qp(Q, b, w0=w, max_iter=max_iter)
    note = f"{name} not certified; redone by active_set"
    return w2, iterations + it2, free, lam, converged, "active_set", note


def blend_weights(G, g, *, solver=None, w0=None, reg=0.0, w_prev=None, temporal=0.0,
                  max_iter=None) -> BlendResult:
    """Thesis 4.1 blend weights by the named solver (:data:`SOLVERS`; default
    :data:`DEFAULT_SOLVER`). G : (d, m) float64, prototype feature vectors G_i^S as columns
    (e.g. stacked marker xyz, mm); g : (d,) float64, the target G^N. Minimises
    ||g - G w||^2 + reg ||w||^2 + temporal ||w - w_prev||^2 subject to sum w = 1, w >= 0.  # 4.1
    w0 : (m,) optional warm start (clipped to the simplex); default: w_prev if given. Returns a
    :class:`BlendResult`; check its ``converged``."""
    G, g, w_prev = _check_problem(G, g, w_prev, temporal, reg)
    Q, b = _quadratic_terms(G, g, reg, temporal, w_prev)
    if w0 is None and w_prev is not None:
        w0 = w_prev
    w, iterations, free, lam, converged, used, note = simplex_qp(Q, b, solver=solver, w0=w0,
                                                               max_iter=max_iter)
    return _result(G, g, w, iterations, free, lam, converged, reg, temporal, w_prev, used, note)


def _result(G, g, w, iterations, free, lam, converged, reg, temporal, w_prev, solver, note=""):
    return BlendResult(
        w=w,
        iterations=iterations,
        active=np.flatnonzero(~free).astype(np.int64),
        residual=float(np.linalg.norm(g - G @ w)),
        objective=_objective(G, g, w, reg, temporal, w_prev),
        multipliers=lam,
        converged=converged,
        solver=solver,
        note=note,
    )


def blend_weights_active_set(G, g, *, w0=None, reg=0.0, w_prev=None, temporal=0.0,
                             ridge=None, max_iter=None) -> BlendResult:
    """Thesis 4.1 blend weights by the project's primal active-set method (the tested
    reference; ``blend_weights(..., solver="active_set")`` without the ``ridge`` keyword).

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
    return _result(G, g, w, iterations, free, lam, converged, reg, temporal, w_prev, "active_set")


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
        solver="slsqp",
    )
