import cv2
import numpy as np
import pytest

from facedetail.errors import InputError
from facedetail.geometry.cameras import look_at
from facedetail.geometry.raster import interpolate, rasterize, uv_to_pixels


def _grid_mesh(n, x0, x1, y0, y1):
    """A regular (n+1)^2-vertex grid of 2 n^2 triangles over [x0, x1] x [y0, y1], (V, 2), (F, 3)."""
    u, v = np.meshgrid(np.linspace(x0, x1, n + 1), np.linspace(y0, y1, n + 1))
    xy = np.stack([u.ravel(), v.ravel()], axis=1)
    i = np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]
    i = i.ravel()
    faces = np.concatenate([np.stack([i, i + 1, i + n + 2], 1),
                            np.stack([i, i + n + 2, i + n + 1], 1)])
    return xy, faces


def test_quad_reproduces_a_linear_attribute_exactly():
    xy = np.array([[3.3, 4.1], [60.7, 2.2], [58.2, 45.9], [1.4, 40.3]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    fid, bary = rasterize(xy, 0.0, faces, 64, 48)
    attr = np.stack([2.0 * xy[:, 0] - 3.0 * xy[:, 1] + 7.0, xy[:, 1]], axis=1)
    val, mask = interpolate(fid, bary, faces, attr)
    yy, xx = np.mgrid[0:48, 0:64]
    assert mask.sum() > 2000 and val.dtype == np.float64
    assert np.abs(val[mask, 0] - (2.0 * xx - 3.0 * yy + 7.0)[mask]).max() < 1e-4
    assert np.abs(val[mask, 1] - yy[mask]).max() < 1e-4
    assert np.all(val[~mask] == 0) and np.all(fid[~mask] == -1)


def test_uv_space_convention_texel_centres():
    T = 16
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    fid, bary = rasterize(uv_to_pixels(uv, T), 0.0, faces, T, T)
    val, mask = interpolate(fid, bary, faces, uv.astype(np.float32))
    assert mask.all() and val.dtype == np.float32
    i, j = np.mgrid[0:T, 0:T]
    assert np.allclose(val[..., 0], (j + 0.5) / T, atol=1e-6)   # u along columns
    assert np.allclose(val[..., 1], (i + 0.5) / T, atol=1e-6)   # row 0 is v = 0, no flip


def test_nearer_triangle_wins_whatever_the_order():
    xy = np.array([[5.0, 5.0], [40.0, 5.0], [5.0, 40.0], [10.0, 10.0], [45.0, 12.0], [12.0, 45.0]])
    depth = np.array([10.0, 10, 10, 5, 5, 5])
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    fid, _ = rasterize(xy, depth, faces, 50, 50)
    fid_r, _ = rasterize(xy, depth, faces[::-1], 50, 50)
    assert fid[15, 15] == 1 and fid[6, 6] == 0
    assert np.array_equal(np.where(fid >= 0, 1 - fid, -1), fid_r)
    # Depth swapped: the other one wins in the overlap.
    fid2, _ = rasterize(xy, depth[::-1], faces, 50, 50)
    assert fid2[15, 15] == 0


def test_coverage_agrees_with_cv2():
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:64, 0:64]
    centres = np.stack([xx.ravel(), yy.ravel()], 1).astype(np.float32)
    for _ in range(6):
        tri = rng.uniform(2, 60, (3, 2))
        fid, _ = rasterize(tri, 0.0, np.array([[0, 1, 2]]), 64, 64)
        ours = fid >= 0
        # Exact reference for pixel-centre sampling: OpenCV's point-in-polygon test.
        contour = tri.astype(np.float32).reshape(-1, 1, 2)
        inside = np.array([cv2.pointPolygonTest(contour, tuple(map(float, p)), False) >= 0
                           for p in centres]).reshape(64, 64)
        assert np.array_equal(ours, inside)
        # cv2.fillPoly is conservative (it also takes the pixels its edges pass through): it
        # contains ours, and the two differ only within a pixel of the boundary.
        ref = np.zeros((64, 64), np.uint8)
        cv2.fillPoly(ref, [np.round(tri * 256).astype(np.int32)], 1, shift=8)
        edge = cv2.dilate(cv2.polylines(np.zeros((64, 64), np.uint8),
                                        [np.round(tri * 256).astype(np.int32)], True, 1, shift=8),
                          np.ones((3, 3), np.uint8)) > 0
        assert not (ours & (ref == 0)).any()
        assert not ((ref > 0) & ~ours & ~edge).any()
        area = abs(np.cross(np.r_[tri[1] - tri[0], 0], np.r_[tri[2] - tri[0], 0])[2]) / 2
        assert abs(ours.sum() - area) < 0.1 * area + 4, (ours.sum(), area)


def test_no_cracks_and_no_overlap_on_a_shared_mesh():
    xy, faces = _grid_mesh(12, 0.3, 50.6, 0.7, 40.2)
    rng = np.random.default_rng(1)
    xy += rng.uniform(-0.4, 0.4, xy.shape) * np.array(((xy[:, 0] > 1) & (xy[:, 0] < 50)
                                                       & (xy[:, 1] > 1) & (xy[:, 1] < 40)))[:, None]
    fid, bary = rasterize(xy, 0.0, faces, 52, 42)
    yy, xx = np.mgrid[0:42, 0:52]
    inside = (xx >= 1) & (xx <= 50) & (yy >= 1) & (yy <= 40)
    assert (fid[inside] >= 0).all()
    assert np.allclose(bary[fid >= 0].sum(axis=1), 1.0, atol=1e-6)
    assert (bary[fid >= 0] >= -1e-6).all()


def test_perspective_correct_interpolation_of_a_slanted_plane():
    cam = look_at((0.0, 0.0, 300.0), (0, 0, 0), fov_x_deg=60.0, width=64, height=64)
    # A large plane strongly slanted in depth: two triangles.
    V = np.array([[-120.0, -100, -250], [120, -100, -250], [120, 100, 150], [-120, 100, 150]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    fid, bary = rasterize(cam.project(V), cam.depth(V), faces, 64, 64, perspective=True)
    pos, mask = interpolate(fid, bary, faces, V)
    yy, xx = np.mgrid[0:64, 0:64]
    pix = np.stack([xx[mask], yy[mask]], 1).astype(np.float64)
    # The interpolated world point lies on the pixel's ray (to float32-barycentric precision).
    back = cam.backproject(pix, cam.depth(pos[mask]))
    err = np.linalg.norm(back - pos[mask], axis=1).max()
    assert mask.sum() > 1000 and err < 1e-3, err
    fid_l, bary_l = rasterize(cam.project(V), cam.depth(V), faces, 64, 64)
    pos_l, _ = interpolate(fid_l, bary_l, faces, V)
    err_l = np.linalg.norm(cam.backproject(pix, cam.depth(pos_l[mask])) - pos_l[mask], axis=1).max()
    assert err_l > 100 * err   # affine interpolation is visibly wrong on such a plane


def test_partly_outside_triangles_are_clipped():
    xy = np.array([[-30.0, -20.0], [80.0, 10.0], [10.0, 90.0]])
    fid, _ = rasterize(xy, 0.0, np.array([[0, 1, 2]]), 32, 32)
    ref = np.zeros((32, 32), np.uint8)
    cv2.fillPoly(ref, [np.round(xy * 256).astype(np.int32)], 1, shift=8)
    assert (fid >= 0).sum() == pytest.approx(ref.sum(), rel=0.03)


@pytest.mark.parametrize("args, match", [
    ((np.zeros((3, 3)), 0.0, [[0, 1, 2]]), r"\(V, 2\)"),
    ((np.zeros((3, 2)), np.zeros(2), [[0, 1, 2]]), "depth"),
    ((np.zeros((3, 2)), 0.0, [[0, 1, 3]]), r"\[0, 3\)"),
    ((np.full((3, 2), np.nan), 0.0, [[0, 1, 2]]), "finite"),
])
def test_bad_input(args, match):
    with pytest.raises(InputError, match=match):
        rasterize(*args, 8, 8)


def test_perspective_needs_positive_depth():
    with pytest.raises(InputError, match="positive"):
        rasterize(np.zeros((3, 2)), 0.0, [[0, 1, 2]], 8, 8, perspective=True)
