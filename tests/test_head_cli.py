"""`facedetail head`: one head as a PLY with UVs and normals, and its albedo PNG beside it."""

import head_common  # noqa: F401  (test cache location)
import numpy as np
from head_common import tiny_head

from facedetail.cli import main
from facedetail.formats.images import read_png, srgb_to_linear
from facedetail.formats.mesh_io import read_ply
from synthetic_capture.head import PRESETS


def test_exports_mesh_and_albedo(tmp_path, capsys):
    out = tmp_path / "head.ply"
    rc = main(["head", "--seed", "0", "--preset", "tiny", "--expression", "smile", "--out", str(out)])
    assert rc == 0
    h = tiny_head(0)
    g = h.geometry(PRESETS["default"].expressions["smile"])
    mesh = read_ply(out)
    assert np.allclose(mesh.vertices, g.detailed, atol=1e-3)           # float32 in the file
    assert np.array_equal(mesh.faces, h.faces)
    assert np.allclose(mesh.uv, h.uv, atol=1e-6)
    assert b"comment TextureFile head_albedo.png" in out.read_bytes()[:400]
    png = read_png(tmp_path / "head_albedo.png")
    assert png.dtype == np.uint8 and png.shape == (h.texture_size, h.texture_size, 3)
    # 8-bit sRGB of the albedo, image top = v = 1 (as mesh viewers expect)
    assert np.abs(srgb_to_linear(png[::-1] / 255.0) - h.albedo()).max() < 0.01


def test_same_seed_same_bytes(tmp_path):
    for d in ("a", "b"):
        assert main(["head", "--seed", "2", "--preset", "tiny", "--expression", "jaw_drop",
                     "--out", str(tmp_path / d / "h.ply")]) == 0
    for f in ("h.ply", "h_albedo.png"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()


def test_unknown_expression_names_the_field_and_the_valid_names(tmp_path, capsys):
    rc = main(["head", "--seed", "0", "--preset", "tiny", "--expression", "grin",
               "--out", str(tmp_path / "h.ply")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert "--expression" in err and "grin" in err and "neutral" in err and "jaw_drop" in err
    assert not list(tmp_path.iterdir())                                # nothing written
