"""Tangent-space normal maps in Mitsuba's normalmap frame (s from dp/du, n interpolated, t = n x s)."""

import numpy as np
import pytest
import trimesh

from facedetail.errors import InputError
from facedetail.formats.mesh_io import TriMesh
from facedetail.geometry.raster import interpolate, rasterize, uv_to_pixels
from facedetail.geometry.tangent_space import (
    angle_weighted_vertex_normals,
    decode_tangent_normals,
    encode_tangent_normals,
    face_dp_du,
    tangent_to_world_normal_map,
    uv_shading_frames,
    world_to_tangent_normal_map,
)

T = 32


def _grid_mesh(n=9, height=None):
    """An n x n vertex grid over [-40, 40]^2 mm (z from ``height``), uv = (x, y) mapped to [0.05, 0.95]."""
    g = np.linspace(-40.0, 40.0, n)
    x, y = np.meshgrid(g, g)
    z = np.zeros_like(x) if height is None else height(x, y)
    vertices = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    uv = np.column_stack([(x.ravel() + 40) / 80 * 0.9 + 0.05, (y.ravel() + 40) / 80 * 0.9 + 0.05])
    k = np.arange(n * n).reshape(n, n)
    a, b, c, d = k[:-1, :-1].ravel(), k[:-1, 1:].ravel(), k[1:, :-1].ravel(), k[1:, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])])  # +Z facing
    return TriMesh(vertices, faces, uv)


def _dome(x, y):
    return np.sqrt(100.0**2 - x**2 - y**2)  # a sphere cap of radius 100 mm


def _random_unit(rng, shape):
    v = rng.normal(size=shape + (3,))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_flat_mesh_frame_is_x_y_z():
    mesh = _grid_mesh()
    frames, covered = uv_shading_frames(mesh, T)
    assert covered.sum() > 0.7 * T * T
    np.testing.assert_allclose(frames[covered], np.broadcast_to(np.eye(3), (covered.sum(), 3, 3)), atol=1e-12)
    N = np.zeros((T, T, 3), np.float32)
    N[...] = [0.6, 0.0, 0.8]
    tangent = world_to_tangent_normal_map(N, mesh)
    np.testing.assert_allclose(tangent[covered], np.broadcast_to([0.6, 0.0, 0.8], (covered.sum(), 3)), atol=1e-7)
    np.testing.assert_array_equal(tangent[~covered], np.broadcast_to([0.0, 0.0, 1.0], ((~covered).sum(), 3)))


def test_mirrored_and_rotated_uvs_turn_the_frame():
    mesh = _grid_mesh()
    N = np.zeros((T, T, 3), np.float32)
    N[...] = [0.6, 0.0, 0.8]
    mirrored = TriMesh(mesh.vertices, mesh.faces, np.column_stack([1.0 - mesh.uv[:, 0], mesh.uv[:, 1]]))
    tangent, valid = world_to_tangent_normal_map(N, mirrored, return_mask=True)
    # s = dp/du = -X, t = n x s = Z x (-X) = -Y
    np.testing.assert_allclose(tangent[valid], np.broadcast_to([-0.6, 0.0, 0.8], (valid.sum(), 3)), atol=1e-7)
    rotated = TriMesh(mesh.vertices, mesh.faces, np.column_stack([mesh.uv[:, 1], 1.0 - mesh.uv[:, 0]]))
    tangent, valid = world_to_tangent_normal_map(N, rotated, return_mask=True)
    # u grows with +Y: s = +Y, t = Z x Y = -X, so N = 0.6 X + 0.8 Z -> (0, -0.6, 0.8)
    np.testing.assert_allclose(tangent[valid], np.broadcast_to([0.0, -0.6, 0.8], (valid.sum(), 3)), atol=1e-7)


def test_dp_du_of_an_affine_parameterisation():
    rng = np.random.default_rng(0)
    A, c = rng.normal(size=(3, 2)), rng.normal(size=3)
    uv = rng.uniform(0, 1, (3, 2))
    p = uv @ A.T + c  # p(u, v) = A (u, v) + c: dp/du = A[:, 0]
    np.testing.assert_allclose(face_dp_du(p, np.array([[0, 1, 2]]), uv), A[:, :1].T, atol=1e-10)


def test_angle_weighted_normals_match_trimesh():
    mesh = _grid_mesh(height=lambda x, y: 0.004 * x**2 - 0.01 * x * y + 3.0 * np.sin(y / 9.0))
    ours = angle_weighted_vertex_normals(mesh.vertices, mesh.faces)
    ref = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).vertex_normals  # angle weighted
    np.testing.assert_allclose(ours, ref, atol=1e-6)
    area = mesh.vertex_normals()
    assert np.abs(ours - area).max() > 1e-4  # a different weighting does differ on this mesh


def test_the_meshs_own_normals_map_to_z():
    mesh = _grid_mesh(height=_dome)
    vn = angle_weighted_vertex_normals(mesh.vertices, mesh.faces)
    face_id, bary = rasterize(uv_to_pixels(mesh.uv, T), np.zeros(len(mesh.uv)), mesh.faces, T, T)
    n, covered = interpolate(face_id, bary, mesh.faces, vn)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)
    tangent, valid = world_to_tangent_normal_map(n, mesh, covered, return_mask=True)
    assert valid.sum() == covered.sum() > 0.7 * T * T
    np.testing.assert_allclose(tangent[valid], np.broadcast_to([0.0, 0.0, 1.0], (valid.sum(), 3)), atol=1e-6)


def test_round_trip_world_tangent_world():
    rng = np.random.default_rng(1)
    mesh = _grid_mesh(height=_dome)
    N = _random_unit(rng, (T, T)).astype(np.float32)
    mask = rng.uniform(size=(T, T)) > 0.2
    tangent, valid = world_to_tangent_normal_map(N, mesh, mask, return_mask=True)
    back, valid_back = tangent_to_world_normal_map(tangent, mesh, mask, return_mask=True)
    np.testing.assert_array_equal(valid, valid_back)
    assert valid.sum() > 0.5 * T * T and not valid[~mask].any()
    np.testing.assert_allclose(back[valid], N[valid], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(tangent[valid], axis=-1), 1.0, atol=1e-6)
    frames, covered = uv_shading_frames(mesh, T)
    s, t, n = frames[covered, 0], frames[covered, 1], frames[covered, 2]
    np.testing.assert_allclose(np.sum(s * n, axis=-1), 0.0, atol=1e-12)
    np.testing.assert_allclose(t, np.cross(n, s), atol=1e-12)


def test_encode_decode():
    flat = np.zeros((2, 2, 3))
    flat[..., 2] = 1.0
    np.testing.assert_array_equal(encode_tangent_normals(flat)[0, 0], [128, 128, 255])
    np.testing.assert_allclose(encode_tangent_normals(flat, np.float32)[0, 0], [0.5, 0.5, 1.0])
    rng = np.random.default_rng(2)
    n = _random_unit(rng, (16, 16))
    assert encode_tangent_normals(n).dtype == np.uint8
    np.testing.assert_allclose(decode_tangent_normals(encode_tangent_normals(n)), n, atol=2.5 / 255)
    np.testing.assert_allclose(decode_tangent_normals(encode_tangent_normals(n, np.uint16)), n, atol=1e-4)
    np.testing.assert_allclose(decode_tangent_normals(encode_tangent_normals(n, np.float32)), n, atol=1e-6)


def test_bad_tangent_input():
    mesh = _grid_mesh()
    with pytest.raises(InputError, match="normals_uv"):
        world_to_tangent_normal_map(np.zeros((8, 9, 3)), mesh)
    with pytest.raises(InputError, match="mask"):
        world_to_tangent_normal_map(np.zeros((8, 8, 3)), mesh, np.ones((4, 4), bool))
    with pytest.raises(InputError, match=r"mesh\.uv"):
        world_to_tangent_normal_map(np.zeros((8, 8, 3)), TriMesh(mesh.vertices, mesh.faces, None))
