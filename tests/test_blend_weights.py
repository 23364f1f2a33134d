"""Thesis 4.1 blend weights: the active-set QP against SLSQP, KKT conditions, degenerate cases."""

import numpy as np
import pytest

from facedetail.errors import InputError
from facedetail.synthesis.blend_weights import (
    blend_weights_active_set,
    blend_weights_reference,
    solve_simplex_qp,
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
