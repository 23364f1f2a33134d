"""Thesis 4.1 blend weights: the active-set QP against SLSQP, KKT conditions, degenerate cases,
termination and anti-cycling, and the established solver (DAQP) beside it."""

from itertools import combinations, product

import numpy as np
import pytest

from facedetail.errors import InputError
from facedetail.synthesis.blend_weights import (
    DEFAULT_SOLVER,
    _quadratic_terms,
    blend_weights,
    blend_weights_active_set,
    blend_weights_reference,
    solve_simplex_qp,
    solve_simplex_qp_daqp,
)


def _scale(G):
    """The problem's natural size: mean squared distance of the prototypes from their mean."""
    Gc = G - G.mean(axis=1, keepdims=True)
    return max(float(np.sum(Gc**2)) / G.shape[1], 1e-300)


def assert_kkt(G, g, w, *, reg=0.0, temporal=0.0, w_prev=None, rtol=1e-9):
    """Check the KKT conditions of min ||g - G w||^2 (+ terms) s.t. sum w = 1, w >= 0 directly."""
    assert abs(w.sum() - 1.0) < 1e-12
    assert (w >= 0).all()
    grad = 2.0 * G.T @ (G @ w - g) + 2.0 * reg * w
    if temporal:
        grad += 2.0 * temporal * (w - w_prev)
    support = w > 0
    nu = grad[support].mean()
    lam = grad - nu
    tol = rtol * (np.abs(G.T @ G).max() + np.abs(G.T @ g).max() + reg + temporal)
    assert np.abs(lam[support]).max() <= tol, f"stationarity on the support: {np.abs(lam[support]).max()} > {tol}"
    assert lam.min() >= -tol, f"negative multiplier {lam.min()} < -{tol}"


def _random_problem(rng, d, m, outside):
    G = rng.normal(size=(d, 1)) * 80.0 + rng.normal(size=(d, m)) * 5.0  # prototypes near a mean face
    g = G @ rng.dirichlet(np.full(m, 0.5)) + rng.normal(size=d) * outside
    return G, g


@pytest.mark.parametrize("outside", [0.0, 2.0, 20.0])
def test_matches_slsqp_on_random_problems(outside):
    rng = np.random.default_rng(7)
    for _ in range(25):
        m = int(rng.integers(2, 22))
        d = int(rng.integers(3, 40))
        G, g = _random_problem(rng, d, m, outside)
        a = blend_weights_active_set(G, g)
        r = blend_weights_reference(G, g)
        assert a.converged and r.converged
        # objective values agree to 1e-9 relative (absolute floor: 1e-14 of the problem's scale)
        assert abs(a.objective - r.objective) <= 1e-9 * r.objective + 1e-14 * _scale(G)
        assert a.objective <= r.objective * (1 + 1e-9) + 1e-14 * _scale(G)
        assert np.isclose(a.residual**2, a.objective, rtol=1e-12, atol=1e-300)
        assert_kkt(G, g, a.w)


def test_weights_match_where_unique():
    # d >= m + 2 random prototypes: strictly convex on the simplex, one minimiser.
    rng = np.random.default_rng(11)
    for _ in range(20):
        m = int(rng.integers(3, 21))
        G, g = _random_problem(rng, m + int(rng.integers(2, 20)), m, float(rng.choice([0.0, 3.0, 30.0])))
        a = blend_weights_active_set(G, g)
        r = blend_weights_reference(G, g)
        np.testing.assert_allclose(a.w, r.w, atol=1e-6)  # SLSQP's own accuracy is ~1e-8 here
        assert set(a.active.tolist()) == set(np.flatnonzero(a.w == 0).tolist())


def test_target_outside_a_triangle_projects_onto_the_hull():
    G = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # triangle (0,0), (1,0), (0,1)
    r = blend_weights_active_set(G, np.array([1.0, 1.0]))  # nearest hull point (0.5, 0.5)
    np.testing.assert_allclose(r.w, [0.0, 0.5, 0.5], atol=1e-12)
    assert r.residual == pytest.approx(np.sqrt(0.5), rel=1e-12)
    r = blend_weights_active_set(G, np.array([3.0, -1.0]))  # nearest hull point: vertex (1, 0)
    np.testing.assert_allclose(r.w, [0.0, 1.0, 0.0], atol=1e-12)
    assert r.residual == pytest.approx(np.sqrt(5.0), rel=1e-12)
    assert_kkt(G, np.array([3.0, -1.0]), r.w)


def test_target_on_a_vertex_gives_that_prototype():
    rng = np.random.default_rng(2)
    G, _ = _random_problem(rng, 12, 20, 0.0)
    for k in (0, 7, 19):
        r = blend_weights_active_set(G, G[:, k])
        assert r.converged
        assert r.w[k] == pytest.approx(1.0, abs=1e-9)
        assert r.residual <= 1e-9 * np.sqrt(_scale(G))
        assert_kkt(G, G[:, k], r.w)


def test_duplicate_prototypes_split_the_weight():
    rng = np.random.default_rng(3)
    G, g = _random_problem(rng, 30, 6, 3.0)
    G_dup = np.column_stack([G, G[:, 2], G[:, 2]])  # prototype 2 three times
    single = blend_weights_active_set(G, g)
    dup = blend_weights_active_set(G_dup, g)
    assert dup.converged
    assert dup.objective == pytest.approx(single.objective, rel=1e-9)
    merged = dup.w[:6].copy()
    merged[2] += dup.w[6] + dup.w[7]
    np.testing.assert_allclose(merged, single.w, atol=1e-9)
    assert_kkt(G_dup, g, dup.w)
    # the duplicated vertex itself as the target
    r = blend_weights_active_set(G_dup, G[:, 2])
    assert r.w[[2, 6, 7]].sum() == pytest.approx(1.0, abs=1e-12)
    assert r.residual <= 1e-9 * np.sqrt(_scale(G))


def test_rank_deficient_prototypes():
    rng = np.random.default_rng(5)
    # d = 3 < m - 1: G^T G has rank 3, every interior target has many exact solutions
    G, g = _random_problem(rng, 3, 20, 0.0)
    r = blend_weights_active_set(G, g)
    assert r.converged and r.residual <= 1e-7 * np.sqrt(_scale(G))
    assert_kkt(G, g, r.w)
    # collinear prototypes in 3D (a one-parameter family), target off the line
    t = rng.uniform(-1, 1, size=10)
    G = np.array([1.0, 2.0, -1.0])[:, None] * t[None, :] + np.array([[5.0], [0.0], [1.0]])
    g = np.array([5.0, 0.0, 1.0]) + 3.0 * np.array([1.0, 2.0, -1.0]) + np.array([0.0, 1.0, 2.0])
    r = blend_weights_active_set(G, g)
    ref = blend_weights_reference(G, g)
    hull_end = G[:, np.argmax(t)]  # the target lies beyond the largest t
    np.testing.assert_allclose(G @ r.w, hull_end, atol=1e-9)
    assert r.objective <= ref.objective * (1 + 1e-9) + 1e-12
    assert_kkt(G, g, r.w)
    # every prototype identical: any weights fit equally
    G = np.tile(np.array([[1.0], [2.0], [3.0]]), (1, 5))
    r = blend_weights_active_set(G, np.array([1.0, 2.0, 4.0]))
    assert r.converged and r.residual == pytest.approx(1.0, rel=1e-12)
    assert abs(r.w.sum() - 1) < 1e-12 and (r.w >= 0).all()


def test_single_prototype_and_degenerate_vertex_start():
    r = blend_weights_active_set(np.array([[1.0], [2.0]]), np.array([0.0, 0.0]))
    np.testing.assert_array_equal(r.w, [1.0])
    # a target at the midpoint of two prototypes when started at a third: degenerate ties
    G = np.array([[0.0, 2.0, 1.0, 1.0], [0.0, 0.0, 1.0, -1.0]])
    r = blend_weights_active_set(G, np.array([1.0, 0.0]), w0=np.array([0.0, 0.0, 1.0, 0.0]))
    assert r.converged and r.residual <= 1e-12
    assert_kkt(G, np.array([1.0, 0.0]), r.w)


def test_warm_start_converges_at_once():
    rng = np.random.default_rng(9)
    G, g = _random_problem(rng, 18, 20, 4.0)
    cold = blend_weights_active_set(G, g)
    warm = blend_weights_active_set(G, g, w0=cold.w)
    assert warm.iterations <= 2 < cold.iterations
    assert warm.objective == pytest.approx(cold.objective, rel=1e-9)


def test_temporal_and_tikhonov_terms_match_reference():
    rng = np.random.default_rng(4)
    G, g = _random_problem(rng, 15, 20, 3.0)
    w_prev = rng.dirichlet(np.ones(20))
    for reg, temporal in [(0.5, 0.0), (0.0, 10.0), (1.0, 100.0)]:
        a = blend_weights_active_set(G, g, reg=reg, temporal=temporal, w_prev=w_prev)
        r = blend_weights_reference(G, g, reg=reg, temporal=temporal, w_prev=w_prev)
        assert a.objective <= r.objective * (1 + 1e-9) + 1e-12
        assert a.objective == pytest.approx(r.objective, rel=1e-9)
        np.testing.assert_allclose(a.w, r.w, atol=1e-6)  # strictly convex: unique
        assert_kkt(G, g, a.w, reg=reg, temporal=temporal, w_prev=w_prev)
    # an overwhelming temporal weight keeps the previous weights
    a = blend_weights_active_set(G, g, temporal=1e12, w_prev=w_prev)
    np.testing.assert_allclose(a.w, w_prev, atol=1e-6)


def test_solve_simplex_qp_reports_multipliers():
    G = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    g = np.array([1.0, 1.0])
    Q, b = G.T @ G, G.T @ g
    w, iterations, free, lam, converged = solve_simplex_qp(Q, b)
    assert converged and free.tolist() == [False, True, True]
    # gradient 2(Qw - b) = (0, -1, -1); nu = -1, so lambda_0 = 1
    np.testing.assert_allclose(lam, [1.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    "G, g, kwargs, field",
    [
        (np.zeros((3, 4)), np.zeros(2), {}, "blend_weights.g"),
        (np.zeros(3), np.zeros(3), {}, "blend_weights.G"),
        (np.full((2, 2), np.nan), np.zeros(2), {}, "blend_weights.G/g"),
        (np.zeros((2, 2)), np.zeros(2), {"temporal": 1.0}, "blend_weights.w_prev"),
        (np.zeros((2, 2)), np.zeros(2), {"reg": -1.0}, "blend_weights.reg/temporal"),
        (np.zeros((2, 2)), np.zeros(2), {"w0": np.ones(3)}, "blend_weights.w0"),
    ],
)
def test_bad_input(G, g, kwargs, field):
    with pytest.raises(InputError, match=field.replace(".", r"\.")):
        blend_weights_active_set(G, g, **kwargs)


# --- termination, anti-cycling (rule (d) of solve_simplex_qp), the certificate -----------------


def _exhaustive_optimum(G, g):
    """min ||g - G w||^2 over the simplex by brute force over the faces: on each support S the
    affine least-squares minimiser (SVD, min-norm), kept where it is >= 0. Independent of the
    solvers; some face's minimiser is the optimum (the minimal face through an optimum, or a
    smaller one where its affine set of minimisers leaves the simplex)."""
    m = G.shape[1]
    best = np.inf
    for k in range(1, m + 1):
        for S in combinations(range(m), k):
            S = list(S)
            w = np.full(k, 1.0 / k)
            if k > 1:
                N = np.linalg.svd(np.ones((1, k)))[2][1:].T  # basis of sum = 0
                w = w + N @ np.linalg.lstsq(G[:, S] @ N, g - G[:, S] @ w, rcond=None)[0]
            if w.min() >= -1e-12:
                best = min(best, float(np.sum((g - G[:, S] @ np.maximum(w, 0)) ** 2)))
    return best


def _one_phase_bound(m):
    """(m + 1)^2: the iterations of one phase of rule (d) (module docstring); a method that
    cycles runs on to max_iter = 10 m + 50, which is larger for the m <= 11 used here."""
    return (m + 1) ** 2


def test_anti_cycling_on_exact_ties_and_simultaneous_activations():
    # A square with two corners duplicated and its centre: targets above the top edge (three
    # vertices tie as the best start, multipliers tie three ways at the optimum), at the centre
    # (the centre and both diagonals fit exactly), on a duplicated corner; started from the
    # bottom edge and its duplicates, which leave the working set together.
    P = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [1, 1], [-1, -1], [0, 0]], float).T
    square_starts = [None, [0, 0, 1, 1, 0, 1, 0], [0, 0, 0, 0, 0, 0, 1], [0, 0, 1, 1, 0, 1, 1],
                     [1, 1, 1, 1, 1, 1, 1]]
    # the 8 corners of a cube, two of them twice, targets beyond a face, an edge and a corner,
    # at the centre; started from the bottom face (with a duplicate), from every corner at once
    C = np.array(list(product([0.0, 1.0], repeat=3))).T
    C = np.column_stack([C, C[:, 0], C[:, 7]])
    cube_starts = [None, [1, 0, 1, 0, 1, 0, 1, 0, 1, 0], [1] * 10]
    problems = [(P, np.array(t), square_starts) for t in ([0.0, 3.0], [0.0, 0.0], [1.0, 1.0], [2.0, 2.0])]
    problems += [(C, np.array(t), cube_starts) for t in ([0.5, 0.5, 2.0], [2.0, 2.0, 0.5],
                                                         [2.0, 2.0, 2.0], [-1.0, -1.0, -1.0],
                                                         [0.5, 0.5, 0.5])]
    for G, g, starts in problems:
        m = G.shape[1]
        best = _exhaustive_optimum(G, g)
        for w0 in [*starts, np.eye(m)[m - 1]]:
            r = blend_weights_active_set(G, g, w0=w0)
            assert r.converged and r.iterations <= _one_phase_bound(m), (g, w0, r.iterations)
            assert r.objective == pytest.approx(best, rel=1e-9, abs=1e-12)
            assert_kkt(G, g, r.w)
            d = blend_weights(G, g, w0=w0, solver="daqp")  # the library on the same ties
            assert d.converged and d.objective == pytest.approx(best, rel=1e-9, abs=1e-12)
    # ties go to the lowest index: above the top edge vertices 0, 1 and 4 (0's duplicate) tie
    # as the start, 0 is taken, and the edge 0-1 is the answer with nothing on the duplicate
    r = blend_weights_active_set(P, np.array([0.0, 3.0]))
    np.testing.assert_allclose(r.w, [0.5, 0.5, 0, 0, 0, 0, 0], atol=1e-12)


def _duplicated_vertex_problem(rng):
    """Prototypes with one of them repeated 1-3 times and a target at, near or between vertices:
    multipliers that are zero to rounding, the setting in which the method can cycle."""
    m = int(rng.integers(3, 8))
    d = int(rng.integers(2, 10))
    G = rng.normal(size=(d, m)) * 5.0
    k = int(rng.integers(m))
    G = np.column_stack([G] + [G[:, k]] * int(rng.integers(1, 4)))
    kind = int(rng.integers(3))
    if kind == 0:
        g = G[:, k] + rng.normal(size=d) * 3
    elif kind == 1:
        g = G[:, k].copy()
    else:
        g = 0.5 * (G[:, k] + G[:, (k + 1) % m]) + rng.normal(size=d) * 2
    return G, g, m


def test_anti_cycling_rule_ends_rounding_cycles():
    # tol = 0 releases multipliers of -1e-17, then the step moves the weights by 1e-17 and the
    # same working sets come back: with the rule of releasing once per phase (no decrease of the
    # objective by more than its rounding) every solve stops within one phase. Problem 170 of
    # this seed cycled to max_iter (110) under the previous rule, which only barred a constraint
    # blocked by itself at alpha = 0.
    rng = np.random.default_rng(2)
    for t in range(200):
        G, g, m_distinct = _duplicated_vertex_problem(rng)
        m = G.shape[1]
        Q, b = _terms(G, g)
        w, iterations, _, lam, _ = solve_simplex_qp(Q, b, tol=0.0)
        assert iterations <= _one_phase_bound(m) < 10 * m + 50, (t, iterations)
        assert abs(w.sum() - 1.0) < 1e-12 and (w >= 0).all()
        # the optimum: duplicates do not change the hull, so the distinct prototypes suffice
        best = _exhaustive_optimum(G[:, :m_distinct], g)
        f = float(np.sum((g - G @ w) ** 2))
        assert f == pytest.approx(best, rel=1e-9, abs=1e-12 * _scale(G)), t
        # what is left uncertified at tol = 0 is zero to rounding, never a real descent
        scale = max(np.abs(np.diag(Q)).max(), np.abs(b).max())
        assert lam.min() >= -1e-11 * scale, t
        # at the default tolerance the same problems are certified
        assert solve_simplex_qp(Q, b)[4], t


def _terms(G, g):
    return _quadratic_terms(G, g, 0.0, 0.0, None)


def test_certificate_checks_stationarity_on_the_free_set():
    # With a large step ridge each full step is a proximal step that stops short of the face's
    # minimiser; the certificate then takes further steps (or reports non-convergence) instead of
    # declaring the point optimal. (Before it was added, every one of these returned converged
    # with the KKT conditions violated.)
    rng = np.random.default_rng(7)
    for _ in range(6):
        m = int(rng.integers(5, 21))
        G, g = _random_problem(rng, int(rng.integers(3, 40)), m, float(rng.choice([0.0, 2.0, 20.0])))
        Q, _ = _terms(G, g)
        r = blend_weights_active_set(G, g, ridge=1e-3 * np.diag(Q).max())
        assert r.converged
        assert_kkt(G, g, r.w)
        ref = blend_weights_active_set(G, g)
        assert r.objective == pytest.approx(ref.objective, rel=1e-9, abs=1e-14 * _scale(G))


def test_max_iter_reports_non_convergence_with_feasible_weights():
    rng = np.random.default_rng(1)
    G, g = _random_problem(rng, 15, 20, 0.0)  # inside: ~one iteration per prototype in the mix
    for solver in ("active_set", "daqp"):
        r = blend_weights(G, g, solver=solver, max_iter=2)
        assert not r.converged, solver
        assert abs(r.w.sum() - 1.0) < 1e-12 and (r.w >= 0).all()
        assert blend_weights(G, g, solver=solver).converged


# --- the established solver (DAQP) beside the project's ----------------------------------------


def _region_problem(rng, outside):
    """A region of 3-8 markers (d = 3k, mm) and 5-20 prototypes, as in benchmarks/blend_qp.py."""
    n, k = int(rng.integers(5, 21)), int(rng.integers(3, 9))
    rest = rng.uniform(-80, 80, size=3 * k)
    G = rest[:, None] + rng.normal(scale=4.0, size=(3 * k, n))
    return G, G @ rng.dirichlet(np.full(n, 0.3)) + rng.normal(scale=outside, size=3 * k)


@pytest.mark.parametrize("outside", [0.0, 0.5, 3.0, 20.0])
def test_daqp_and_active_set_agree_on_random_problems(outside):
    rng = np.random.default_rng(17)
    for t in range(40):
        G, g = _region_problem(rng, outside) if t % 2 else _random_problem(
            rng, int(rng.integers(3, 40)), int(rng.integers(2, 22)), outside)
        kw = {}
        if t % 5 == 0:
            kw = {"reg": 0.5, "temporal": 10.0, "w_prev": rng.dirichlet(np.ones(G.shape[1]))}
        a = blend_weights(G, g, solver="active_set", **kw)
        d = blend_weights(G, g, solver="daqp", **kw)
        assert a.converged and d.converged and a.solver == "active_set"
        assert abs(a.objective - d.objective) <= 1e-9 * a.objective + 1e-14 * _scale(G), t
        assert_kkt(G, g, d.w, **kw)
        if G.shape[0] >= G.shape[1] + 2 or kw:  # strictly convex: one minimiser
            np.testing.assert_allclose(d.w, a.w, atol=1e-7)
    # the same with the warm start the synthesizer uses (the previous edit's weights)
    G, g = _region_problem(rng, 3.0)
    prev = blend_weights(G, g).w
    step = g + rng.normal(scale=0.3, size=g.shape)
    assert blend_weights(G, step, w0=prev).objective == pytest.approx(
        blend_weights_active_set(G, step).objective, rel=1e-9)


def test_default_solver_is_daqp_and_names_are_checked():
    rng = np.random.default_rng(3)
    G, g = _region_problem(rng, 3.0)
    r = blend_weights(G, g)
    assert DEFAULT_SOLVER == "daqp" and r.solver == "daqp" and r.converged and r.note == ""
    assert blend_weights(np.array([[1.0], [2.0]]), np.zeros(2)).w.tolist() == [1.0]
    with pytest.raises(InputError, match=r"blend_weights\.solver"):
        blend_weights(G, g, solver="cvxopt")


def test_uncertified_daqp_solve_is_redone_by_active_set(monkeypatch):
    from facedetail.synthesis import blend_weights as bw

    rng = np.random.default_rng(4)
    G, g = _region_problem(rng, 3.0)
    monkeypatch.setattr(bw, "DAQP_SETTINGS", {"iter_limit": 1})  # DAQP stops unsolved
    assert not solve_simplex_qp_daqp(*_terms(G, g))[4]
    r = blend_weights(G, g, solver="daqp")
    assert r.converged and r.solver == "active_set" and "daqp" in r.note
    assert r.objective == pytest.approx(blend_weights_active_set(G, g).objective, rel=1e-9)
    assert_kkt(G, g, r.w)


def test_daqp_weights_are_as_sparse_as_the_active_sets():
    """A target on one prototype is that prototype alone with either solver: DAQP's
    rounding-level weights (degenerate bounds with a zero multiplier) are exact zeros, which
    the regions' blend skips (they cost an edit 2x its time when they were not)."""
    from facedetail.synthesis.blend_weights import blend_weights

    rng = np.random.default_rng(7)
    G = rng.normal(0, 3.0, (9, 12))            # (d, m): 12 prototypes as columns
    for k in (0, 5, 11):
        for solver in ("daqp", "active_set"):
            w = blend_weights(G, G[:, k], solver=solver).w
            assert np.count_nonzero(w) == 1 and w[k] == 1.0, (solver, k, w)
