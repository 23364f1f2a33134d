"""Point, reprojection and mesh-to-surface errors in mm against closed-form cases."""

import numpy as np
import pytest
import trimesh

from facedetail.errors import InputError
from facedetail.geometry.cameras import look_at
from validation.scoring.metrics_geometry import (
    mesh_distance_mm,
    point_errors_mm,
    point_to_mesh_distance_mm,
    reprojection_stats,
)


def test_point_errors_hand_computed_with_missing_markers():
    true = np.array([[0.0, 0, 0], [10, 0, 0], [0, 10, 0], [5, 5, 5]])
    est = true + np.array([[3.0, 4, 0], [0, 0, 1], [0, 2, 0], [np.nan, np.nan, np.nan]])
    found = np.array([True, True, True, False])
    s = point_errors_mm(est, true, found)
    assert s["count"] == 3 and s["missing"] == 1
    assert s["mean"] == pytest.approx((5 + 1 + 2) / 3)
    assert s["median"] == pytest.approx(2.0)
    assert s["rms"] == pytest.approx(np.sqrt((25 + 1 + 4) / 3))
    assert s["max"] == pytest.approx(5.0)
    assert point_errors_mm(est, true, np.zeros(4, bool)) == {"count": 0, "missing": 4}
    with pytest.raises(InputError, match="est: expected finite"):
        point_errors_mm(est, true)                        # the NaN row counted as found
    with pytest.raises(InputError, match=r"est: expected \(4, 3\)"):
        point_errors_mm(est[:3], true, found)


def test_reprojection_known_pixel_offsets():
    cam = look_at([0.0, 0, 500], [0.0, 0, 0], fov_x_deg=30, width=128, height=96)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-40, 40, (20, 3))
    offset = np.array([3.0, -4.0])                        # 5 px
    s = reprojection_stats(cam, pts, cam.project(pts) + offset)
    assert s["count"] == 20
    for k in ("mean", "median", "rms", "max"):
        assert s[k] == pytest.approx(5.0, abs=1e-9)
    found = np.arange(20) < 5
    obs = cam.project(pts)
    obs[~found] = 1e6                                     # not observed: ignored
    assert reprojection_stats(cam, pts, obs, found)["max"] == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(InputError, match="behind the camera"):
        reprojection_stats(cam, np.array([[0.0, 0, 600]]), np.zeros((1, 2)))


def _box_distance(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Unsigned distance to the surface of an axis-aligned box centred at 0 (closed form)."""
    q = np.abs(p) - half
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    inside = -np.max(q, axis=1)
    return np.where((q > 0).any(axis=1), outside, inside)


def test_point_to_box_surface_matches_closed_form():
    half = np.array([30.0, 20.0, 10.0])
    box = trimesh.creation.box(extents=2 * half)         # 12 large triangles
    rng = np.random.default_rng(1)
    pts = rng.uniform(-60, 60, (500, 3))
    d = point_to_mesh_distance_mm(pts, box.vertices, box.faces, chunk=64)
    np.testing.assert_allclose(d, _box_distance(pts, half), atol=1e-9)


def test_pruned_search_equals_brute_force_on_an_uneven_mesh():
    # an icosphere with a few triangles stretched far out: r_max is large, centroids uneven
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=20.0)
    v = sphere.vertices.copy()
    v[:3] *= 4.0
    rng = np.random.default_rng(2)
    pts = rng.normal(0, 30, (300, 3))
    d = point_to_mesh_distance_mm(pts, v, sphere.faces, chunk=50)
    tri = v[sphere.faces]
    rows = np.repeat(np.arange(len(pts)), len(tri))
    cp = trimesh.triangles.closest_point(np.tile(tri, (len(pts), 1, 1)), pts[rows])
    brute = np.linalg.norm(cp - pts[rows], axis=1).reshape(len(pts), len(tri)).min(axis=1)
    np.testing.assert_allclose(d, brute, atol=1e-9)


def test_mesh_distance_of_a_grown_box():
    half = np.array([30.0, 20.0, 10.0])
    box = trimesh.creation.box(extents=2 * half)
    grown = trimesh.creation.box(extents=2 * (half + 0.5)).subdivide().subdivide()
    s = mesh_distance_mm(grown.vertices, box.vertices, box.faces)
    expected = _box_distance(grown.vertices, half)        # 0.5 mm on faces, more at the corners
    assert s["count"] == len(grown.vertices)
    assert s["mean"] == pytest.approx(expected.mean())
    assert s["rms"] == pytest.approx(np.sqrt(np.mean(expected ** 2)))
    assert s["p90"] == pytest.approx(np.percentile(expected, 90))
    assert s["max"] == pytest.approx(0.5 * np.sqrt(3))
    # vertices with exactly one coordinate on the grown box lie over a face interior: 0.5 mm
    # (subdividing twice puts the others at 0 or ±15.25 mm, inside the inner box's extent)
    on_face = (np.abs(np.abs(grown.vertices) - (half + 0.5)) < 1e-9).sum(axis=1) == 1
    sel = mesh_distance_mm(grown.vertices, box.vertices, box.faces, mask=on_face)
    assert sel["count"] == on_face.sum() > 0
    assert sel["mean"] == pytest.approx(0.5, abs=1e-9) and sel["max"] == pytest.approx(0.5, abs=1e-9)


def test_mesh_distance_bad_faces():
    v = np.zeros((3, 3))
    with pytest.raises(InputError, match="faces: vertex index out of range"):
        mesh_distance_mm(v, v, np.array([[0, 1, 3]]))
    with pytest.raises(InputError, match="faces: expected"):
        mesh_distance_mm(v, v, np.zeros((0, 3), int))
    with pytest.raises(InputError, match="mask: expected a bool array"):
        mesh_distance_mm(v, v, np.array([[0, 1, 2]]), mask=np.ones(2, bool))


def test_surface_distance_on_mixed_triangle_sizes_equals_brute_force():
    """A fine patch beside coarse triangles (a scan's face beside its crown): the grouped search
    must find exactly what testing every triangle finds."""
    import trimesh

    from validation.scoring.metrics_geometry import SurfaceDistance
    rng = np.random.default_rng(7)
    fine = trimesh.creation.icosphere(subdivisions=5, radius=50.0)
    coarse = trimesh.creation.icosphere(subdivisions=1, radius=80.0)
    v = np.concatenate([fine.vertices, coarse.vertices + [200.0, 0, 0]])
    f = np.concatenate([fine.faces, coarse.faces + len(fine.vertices)])
    pts = np.concatenate([rng.normal(0, 40, (300, 3)), rng.normal([200.0, 0, 0], 60, (200, 3)),
                          rng.normal([100.0, 0, 0], 30, (100, 3))])
    tri = v[f]
    brute = np.array([np.linalg.norm(trimesh.triangles.closest_point(
        tri, np.repeat(p[None], len(tri), 0)) - p, axis=1).min() for p in pts])
    sd = SurfaceDistance(v, f)
    assert len(sd.groups) >= 2
    np.testing.assert_allclose(sd.to(pts, chunk=97), brute, rtol=0, atol=1e-9)


def test_the_face_splits_at_the_chin_marker_less_its_margin():
    """face_parts: below the chin is lower than the chin marker by more than CHIN_MARGIN_MM
    (world +Y up); without a marker called chin there is no split."""
    from types import SimpleNamespace

    from validation.scoring.score import CHIN_MARGIN_MM, face_parts
    y = np.array([40.0, 0.0, -60.0, -64.0, -66.0, -90.0])
    generic = SimpleNamespace(vertices=np.stack([np.zeros(6), y, np.zeros(6)], 1))
    markers = SimpleNamespace(ids=("nose_tip", "chin"), vertex_indices=np.array([1, 2]))
    below = face_parts(generic, markers, np.array([0, 3, 4, 5]))
    assert CHIN_MARGIN_MM == 5.0
    assert below.tolist() == [False, False, True, True]     # -64 is within 5 mm of -60
    assert face_parts(generic, SimpleNamespace(ids=("nose_tip",), vertex_indices=np.array([1])),
                      np.arange(6)) is None
