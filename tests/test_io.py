"""EXR, PNG, PLY and JSON writers: write-then-read round trips, atomicity, determinism."""

import os

import colour
import numpy as np
import OpenEXR
import pytest
import trimesh

from facedetail.errors import InputError, LockedError
from facedetail.formats import atomic
from facedetail.formats.exr import (
    COMPRESSION,
    ZSTD_LEVEL,
    exr_size,
    read_exr,
    write_exr,
    zstd_level,
)
from facedetail.formats.images import (
    linear_to_srgb,
    normals_to_png,
    png_size,
    read_png,
    srgb_to_linear,
    write_png,
)
from facedetail.formats.mesh_io import TriMesh, read_ply, vertex_normals, write_ply


@pytest.mark.parametrize("compression", sorted(COMPRESSION))
def test_exr_round_trip_layers(tmp_path, compression):
    rng = np.random.default_rng(0)
    depth = rng.random((70, 9), dtype=np.float32)
    depth[3, 4], depth[5, 6], depth[:20] = np.nan, -np.inf, 0.0  # runs of zeros, non-finite
    layers = {"RGB": rng.random((70, 9, 3), dtype=np.float32),
              "normal": rng.standard_normal((70, 9, 3)).astype(np.float32),
              "depth": depth,
              "uv": rng.random((70, 9, 2), dtype=np.float32)}
    write_exr(tmp_path / "a.exr", layers, compression=compression)
    back = read_exr(tmp_path / "a.exr")
    assert set(back) == set(layers)
    for k in layers:   # lossless: the same bits
        assert back[k].dtype == np.float32
        np.testing.assert_array_equal(back[k].view(np.uint32), layers[k].view(np.uint32))
    assert exr_size(tmp_path / "a.exr") == (9, 70)
    with OpenEXR.File(str(tmp_path / "a.exr"), header_only=True) as f:
        assert f.header()["compression"] == COMPRESSION[compression]
    # same input, same bytes
    write_exr(tmp_path / "b.exr", layers, compression=compression)
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()


def test_exr_zstd_level_reaches_the_writer(tmp_path):
    """The project's Zstandard level is in force once exr is imported, and the library's writer
    uses it: another level writes other bytes (both lossless)."""
    assert zstd_level() == ZSTD_LEVEL
    y, x = np.mgrid[:256, :256].astype(np.float32)
    rng = np.random.default_rng(1)
    img = {"z": np.sin(x / 9) * np.cos(y / 13) + 1e-3 * rng.standard_normal((256, 256))
           .astype(np.float32)}
    write_exr(tmp_path / "fast.exr", img)
    try:
        assert zstd_level(9) == 9
        write_exr(tmp_path / "small.exr", img)
    finally:
        zstd_level(ZSTD_LEVEL)
    fast, small = (tmp_path / "fast.exr").read_bytes(), (tmp_path / "small.exr").read_bytes()
    assert fast != small and len(small) < len(fast)
    for f in ("fast.exr", "small.exr"):
        np.testing.assert_array_equal(read_exr(tmp_path / f)["z"], img["z"])


def test_exr_unknown_compression(tmp_path):
    with pytest.raises(ValueError, match="compression 'lzw' is not one of"):
        write_exr(tmp_path / "a.exr", np.zeros((2, 2, 3), np.float32), compression="lzw")
    assert not list(tmp_path.iterdir())


def test_exr_errors(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        read_exr(tmp_path / "nope.exr")
    (tmp_path / "bad.exr").write_bytes(b"not an exr")
    with pytest.raises(InputError, match="not a readable EXR"):
        read_exr(tmp_path / "bad.exr")


def test_png_round_trip_and_size(tmp_path):
    img = np.random.default_rng(1).integers(0, 256, (5, 8, 3), dtype=np.uint8)
    write_png(tmp_path / "a.png", img)
    np.testing.assert_array_equal(read_png(tmp_path / "a.png"), img)
    assert png_size(tmp_path / "a.png") == (8, 5)
    img16 = np.random.default_rng(1).integers(0, 65536, (5, 8), dtype=np.uint16)
    write_png(tmp_path / "b.png", img16)
    np.testing.assert_array_equal(read_png(tmp_path / "b.png"), img16)


def test_srgb_curve_matches_colour_science():
    v = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(srgb_to_linear(v), colour.cctf_decoding(v, function="sRGB"), atol=1e-6)
    np.testing.assert_allclose(linear_to_srgb(v), colour.cctf_encoding(v, function="sRGB"), atol=1e-6)
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(v)), v, atol=1e-6)


def test_normals_png_encoding():
    n = np.array([[[0, 0, 1.0], [-1.0, 0, 0]]], np.float32)
    np.testing.assert_array_equal(normals_to_png(n), [[[128, 128, 255], [0, 128, 128]]])


def test_ply_round_trip_against_trimesh(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=90.0)
    uv = np.random.default_rng(2).random((len(sphere.vertices), 2))
    mesh = TriMesh(sphere.vertices, sphere.faces, uv)
    write_ply(tmp_path / "s.ply", mesh, normals=vertex_normals(sphere.vertices, sphere.faces))
    back = read_ply(tmp_path / "s.ply")
    np.testing.assert_allclose(back.vertices, sphere.vertices, atol=1e-4)  # float32 on disk
    np.testing.assert_array_equal(back.faces, sphere.faces)
    np.testing.assert_allclose(back.uv, uv, atol=1e-7)

def test_ply_fast_reader_equals_trimesh_and_other_layouts_still_read(tmp_path):
    """Our own PLY layout is parsed with numpy; it must give what trimesh gives, and PLYs in
    other layouts (ASCII, from trimesh's exporter) must still read through trimesh."""
    from facedetail.formats.mesh_io import _read_simple_ply
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=50.0)
    uv = np.random.default_rng(3).random((len(sphere.vertices), 2))
    write_ply(tmp_path / "ours.ply", TriMesh(sphere.vertices, sphere.faces, uv))
    fast = _read_simple_ply((tmp_path / "ours.ply").read_bytes())
    tm = trimesh.load(tmp_path / "ours.ply", process=False, maintain_order=True)
    np.testing.assert_array_equal(fast.vertices, np.asarray(tm.vertices, np.float64))
    np.testing.assert_array_equal(fast.faces, tm.faces)
    (tmp_path / "ascii.ply").write_bytes(trimesh.exchange.ply.export_ply(sphere, encoding="ascii"))
    assert _read_simple_ply((tmp_path / "ascii.ply").read_bytes()) is None
    back = read_ply(tmp_path / "ascii.ply")
    np.testing.assert_allclose(back.vertices, sphere.vertices, atol=1e-6)
    np.testing.assert_array_equal(back.faces, sphere.faces)


def test_a_point_set_ply_reads_back_and_trimesh_sees_its_points(tmp_path):
    from facedetail.formats.mesh_io import read_vertices_ply, write_vertices_ply
    v = np.random.default_rng(5).normal(0, 60.0, (500, 3))
    write_vertices_ply(tmp_path / "p.ply", v, np.tile([0.0, 0.0, 1.0], (500, 1)))
    back = read_vertices_ply(tmp_path / "p.ply")
    np.testing.assert_array_equal(back.vertices, v.astype(np.float32).astype(np.float64))
    assert back.faces.shape == (0, 3) and back.uv is None
    cloud = trimesh.load(tmp_path / "p.ply", process=False)
    np.testing.assert_array_equal(np.asarray(cloud.vertices), back.vertices)
    with pytest.raises(InputError, match="p.ply"):
        read_ply(tmp_path / "p.ply")              # a mesh reader wants faces
    (tmp_path / "a.ply").write_text("ply\nformat ascii 1.0\nend_header\n")
    with pytest.raises(InputError, match="a.ply.*binary"):
        read_vertices_ply(tmp_path / "a.ply")
    with pytest.raises(InputError, match="none.ply.*not found"):
        read_vertices_ply(tmp_path / "none.ply")


def test_vertex_normals_equal_a_plain_scatter_add():
    rng = np.random.default_rng(4)
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=90.0)
    v = sphere.vertices + rng.normal(0, 0.5, sphere.vertices.shape)
    f = sphere.faces
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    ref = np.zeros_like(v)
    for k in range(3):
        np.add.at(ref, f[:, k], fn)
    ref /= np.linalg.norm(ref, axis=1, keepdims=True)
    np.testing.assert_allclose(vertex_normals(v, f), ref, atol=1e-12)


def test_vertex_normals_of_a_fine_sphere_are_radial():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=90.0)
    n = vertex_normals(sphere.vertices, sphere.faces)
    cos = np.clip(np.sum(n * sphere.vertices / 90.0, axis=1), -1, 1)
    assert np.degrees(np.arccos(cos.min())) < 0.5  # 0.34 deg measured: the tessellation's error


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    p = tmp_path / "x.json"
    atomic.write_json(p, {"a": 1})

    def boom(tmp):
        tmp.write_text("half")
        raise RuntimeError("crash midway")

    with pytest.raises(RuntimeError):
        atomic.write_with(p, boom)
    assert p.read_text() == '{\n  "a": 1\n}\n'
    assert sorted(os.listdir(tmp_path)) == ["x.json"], "no temporary file is left behind"


def test_folder_lock_refuses_second_writer(tmp_path):
    with atomic.folder_lock(tmp_path):
        with pytest.raises(LockedError, match="another process"):
            with atomic.folder_lock(tmp_path):
                pass
    with atomic.folder_lock(tmp_path):  # released again
        pass
