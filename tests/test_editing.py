"""Thesis 4.3.1 editing constraint: each control point stays within its prototypes' range."""

import itertools

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from facedetail.errors import InputError
from facedetail.synthesis.blend_weights import BlendNotConverged
from facedetail.synthesis.editing import PrototypeRange

CUBE = np.array(list(itertools.product([0.0, 2.0], repeat=3)))  # 8 corners of [0, 2]^3


def _prototypes(rng, m=20, M=5):
    """Marker j of prototype i: a rest position plus an expression offset of a few mm."""
    rest = rng.uniform(-80, 80, (1, M, 3))
    return rest + rng.normal(scale=3.0, size=(m, M, 3))


def test_requests_inside_stay_exact():
    rng = np.random.default_rng(0)
    P = _prototypes(rng)
    rng_w = rng.dirichlet(np.ones(P.shape[0]), size=P.shape[1])  # a convex combination per marker
    inside = np.einsum("jm,mjk->jk", rng_w, P)
    for mode in ("hull", "box"):
        clamped, report = PrototypeRange(P, mode=mode).clamp(inside)
        np.testing.assert_array_equal(clamped, inside)
        assert report == []


def test_outside_is_clamped_onto_the_cube_boundary_and_reported():
    P = np.stack([CUBE, CUBE + 10.0], axis=1)  # two markers, each spanning a cube
    requested = np.array([[3.0, 1.0, -0.5], [11.0, 11.0, 11.0]])  # marker 0 outside, marker 1 inside
    r = PrototypeRange(P, marker_ids=("brow_inner_l", "chin"))
    clamped, report = r.clamp(requested)
    np.testing.assert_allclose(clamped[0], [2.0, 1.0, 0.0], atol=1e-9)  # nearest cube point
    np.testing.assert_array_equal(clamped[1], requested[1])
    assert len(report) == 1
    entry = report[0]
    assert entry["marker"] == "brow_inner_l"
    assert entry["requested"] == [3.0, 1.0, -0.5]
    np.testing.assert_allclose(entry["clamped"], [2.0, 1.0, 0.0], atol=1e-9)
    assert entry["distance_mm"] == pytest.approx(np.hypot(1.0, 0.5), rel=1e-9)
    # the box of a cube is the cube: the same answer
    np.testing.assert_allclose(PrototypeRange(P, mode="box").clamp(requested)[0], clamped, atol=1e-9)


def test_hull_is_tighter_than_the_box():
    tetra = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])[:, None, :]
    x = np.array([[0.8, 0.8, 0.8]])  # inside the unit box, outside the tetrahedron
    box, box_report = PrototypeRange(tetra, mode="box").clamp(x)
    hull, hull_report = PrototypeRange(tetra).clamp(x)
    np.testing.assert_array_equal(box, x)
    assert box_report == []
    np.testing.assert_allclose(hull, [[1 / 3, 1 / 3, 1 / 3]], atol=1e-9)  # nearest face point
    assert hull_report[0]["distance_mm"] == pytest.approx(np.sqrt(3) * (0.8 - 1 / 3), rel=1e-9)


def test_clamped_points_are_the_nearest_hull_points():
    rng = np.random.default_rng(1)
    P = _prototypes(rng, m=20, M=6)
    requested = P.mean(axis=0) + rng.normal(scale=10.0, size=(6, 3))
    clamped, report = PrototypeRange(P).clamp(requested)
    assert len(report) >= 3
    for j in range(6):
        x, c, V = requested[j], clamped[j], P[:, j]
        eq = ConvexHull(V).equations
        assert (eq[:, :3] @ c + eq[:, 3]).max() <= 1e-9  # c is in the hull ...
        # ... and is the projection: (x - c) . (v - c) <= 0 for every vertex v
        assert ((V - c) @ (x - c)).max() <= 1e-9 * max(1.0, np.linalg.norm(x - c))
        moved = [e for e in report if e["marker"] == j]
        if moved:
            assert (eq[:, :3] @ c + eq[:, 3]).max() >= -1e-9  # on the boundary
            assert moved[0]["distance_mm"] == pytest.approx(np.linalg.norm(x - c))


def test_degenerate_prototype_ranges():
    square = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])  # a flat range
    fixed = np.tile([[5.0, 5.0, 5.0]], (4, 1))  # a marker that never moves
    segment = np.array([[0.0, 0, 0], [2, 0, 0], [1, 0, 0], [0.5, 0, 0]])  # collinear
    P = np.stack([square, fixed, segment], axis=1)
    requested = np.array([[0.5, 0.5, 3.0], [6.0, 5.0, 5.0], [3.0, 1.0, 0.0]])
    clamped, report = PrototypeRange(P).clamp(requested)
    np.testing.assert_allclose(clamped, [[0.5, 0.5, 0.0], [5.0, 5.0, 5.0], [2.0, 0.0, 0.0]], atol=1e-9)
    np.testing.assert_allclose([e["distance_mm"] for e in report], [3.0, 1.0, np.sqrt(2.0)], rtol=1e-9)
    # a request on the flat range stays exact
    on = np.array([[0.25, 0.75, 0.0], [5.0, 5.0, 5.0], [1.5, 0.0, 0.0]])
    np.testing.assert_array_equal(PrototypeRange(P).clamp(on)[0], on)


def test_bad_editing_input():
    with pytest.raises(InputError, match=r"editing\.prototype_markers"):
        PrototypeRange(np.zeros((3, 4, 2)))
    with pytest.raises(InputError, match=r"editing\.requested"):
        PrototypeRange(np.zeros((3, 4, 3))).clamp(np.zeros((5, 3)))
    with pytest.raises(InputError, match=r"editing\.mode"):
        PrototypeRange(np.zeros((3, 4, 3)), mode="sphere")
    with pytest.raises(InputError, match=r"editing\.marker_ids"):
        PrototypeRange(np.zeros((3, 4, 3)), marker_ids=("a",))


def test_both_solvers_give_the_same_projection_and_entries_keep_their_keys():
    rng = np.random.default_rng(5)
    P = _prototypes(rng, m=20, M=6)
    requested = P.mean(axis=0) + rng.normal(scale=10.0, size=(6, 3))
    ours, ours_report = PrototypeRange(P, solver="active_set").clamp(requested)
    lib, lib_report = PrototypeRange(P).clamp(requested)  # the default: DAQP
    np.testing.assert_allclose(lib, ours, atol=1e-9)
    assert [e["marker"] for e in lib_report] == [e["marker"] for e in ours_report]
    for e in lib_report + ours_report:  # a converged projection's entry is as before
        assert set(e) == {"marker", "requested", "clamped", "distance_mm"}


def test_non_converged_projection_is_reported_or_raised(monkeypatch):
    from facedetail.synthesis import editing

    real = editing.simplex_qp
    monkeypatch.setattr(editing, "simplex_qp", lambda *a, **k: real(*a, **{**k, "max_iter": 1}))
    rng = np.random.default_rng(1)
    P = _prototypes(rng, m=20, M=6)
    requested = P.mean(axis=0) + rng.normal(scale=10.0, size=(6, 3))
    clamped, report = PrototypeRange(P, marker_ids=[f"m{j}" for j in range(6)]).clamp(requested)
    failed = [e for e in report if e.get("converged") is False]
    assert failed, report
    for e in failed:
        assert e["iterations"] >= 1 and e["solver"] in ("active_set", "daqp")
        assert "not certified" in e["message"]
        j = int(e["marker"][1:])
        eq = ConvexHull(P[:, j]).equations  # feasible: still a point of the range
        assert (eq[:, :3] @ clamped[j] + eq[:, 3]).max() <= 1e-9
    with pytest.raises(BlendNotConverged, match="marker"):
        PrototypeRange(P, strict=True).clamp(requested)
