"""The capture reader: round trip, and one clear error per kind of bad capture.json."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
from capture_factory import H, W, make_capture

from facedetail.errors import InputError
from facedetail.formats.capture_format import COMPLETE_FILE, read_capture
from facedetail.formats.exr import write_exr
from facedetail.formats.images import write_png


def test_round_trip(tmp_path):
    cap = make_capture(tmp_path)
    back = read_capture(tmp_path)
    assert back.expressions == cap.expressions and back.neutral == cap.neutral
    for v, cam in cap.cameras.items():
        np.testing.assert_array_equal(back.cameras[v].K, cam.K)
        np.testing.assert_array_equal(back.cameras[v].R_w2c, cam.R_w2c)
        np.testing.assert_array_equal(back.cameras[v].t_w2c_mm, cam.t_w2c_mm)
    np.testing.assert_allclose(back.light.direction, cap.light.direction)
    assert back.markers.ids == cap.markers.ids
    img = back.load_image("smile", "center", "exr")
    assert img.shape == (H, W, 3) and img.dtype == np.float32


def _edit(doc, path, value):
    keys = path.split(".")
    obj = doc
    for k in keys[:-1]:
        obj = obj[int(k)] if isinstance(obj, list) else obj[k]
    last = keys[-1]
    if value is _DELETE:
        del obj[last]
    elif isinstance(obj, list):
        obj[int(last)] = value
    else:
        obj[last] = value


_DELETE = object()

# (what is changed, new value, the field the error must name, words the message must contain)
BAD_FIELDS = [
    ("schema_version", 99, "schema_version", "expected 1, got 99"),
    ("units", "cm", "units", 'expected "mm"'),
    ("cameras.left", _DELETE, "cameras.left", "required field is missing"),
    ("cameras.left.K", [[1, 0, 0], [0, 1, 0]], "cameras.left.K", "expected 3x3 numbers, got 2x3"),
    ("cameras.left.K", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], "cameras.left.K",
     "expected 3x3 numbers, got 3x4"),
    ("cameras.center.K", [[500, 0, 16], [0, 500, 12], [0, 0, "x"]], "cameras.center.K", "finite numbers"),
    ("cameras.center.K", [[-500, 0, 16], [0, 500, 12], [0, 0, 1]], "cameras.center.K", "fx, fy > 0"),
    ("cameras.right.R_w2c", [[1, 0, 0], [0, 1, 0], [0, 0, 2]], "cameras.right.R_w2c", "rotation"),
    ("cameras.right.R_w2c", [[1, 0, 0], [0, 1, 0], [0, 0, -1]], "cameras.right.R_w2c", "det"),
    ("cameras.right.t_w2c_mm", [0, 0], "cameras.right.t_w2c_mm", "expected 3 numbers"),
    ("cameras.left.width", 0, "cameras.left.width", "expected an integer > 0"),
    ("cameras.left.height", 24.5, "cameras.left.height", "expected an integer"),
    ("light.type", "laser", "light.type", "expected one of projector, point, directional"),
    ("light.direction", [0, 0, 0], "light.direction", "length 0"),
    ("light.intensity", -1, "light.intensity", "expected a number > 0"),
    ("light.fov_deg", 200, "light.fov_deg", "below 180"),
    ("light.position_mm", _DELETE, "light.position_mm", "required field is missing"),
    ("ambient", -0.1, "ambient", "expected a number >= 0"),
    ("expressions", [], "expressions", "non-empty list"),
    ("expressions", ["neutral", "neutral"], "expressions", "duplicates"),
    ("neutral", "grin", "neutral", "expected one of the expressions"),
    ("markers.vertex_indices", [0, 1, 2], "markers.vertex_indices", "expected 5 vertex indices"),
    ("markers.vertex_indices.2", 10 ** 6, "markers.vertex_indices[2]", "expected an index below"),
    ("markers.ids", ["a", "a", "b", "c", "d"], "markers.ids", "unique"),
    ("frames.smile.left.png", "../outside.png", "frames.smile.left.png", "inside the dataset"),
    ("frames.smile.left.png", "frames/smile/nothere.png", "frames.smile.left.png", "file not found"),
    ("frames.smile", _DELETE, "frames.smile", "required field is missing"),
    ("generic_head", "missing.ply", "generic_head", "file not found"),
]


def _snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("path,value,field,words", BAD_FIELDS,
                         ids=[f"{b[0]}={b[1] if b[1] is not _DELETE else 'deleted'}" for b in BAD_FIELDS])
def test_bad_field_is_named(tmp_path, path, value, field, words):
    make_capture(tmp_path)
    doc = json.loads((tmp_path / "capture.json").read_text())
    _edit(doc, path, value)
    (tmp_path / "capture.json").write_text(json.dumps(doc))
    before = _snapshot(tmp_path)
    with pytest.raises(InputError) as info:
        read_capture(tmp_path)
    msg = str(info.value)
    assert msg.startswith(str(tmp_path / "capture.json") + ": " + field + ": "), msg
    assert words in msg, msg
    assert _snapshot(tmp_path) == before, "the reader must change nothing on disk"


def test_missing_capture_json(tmp_path):
    with pytest.raises(InputError, match="capture.json: file not found"):
        read_capture(tmp_path)


def test_invalid_json(tmp_path):
    make_capture(tmp_path)
    (tmp_path / "capture.json").write_text("{ not json")
    with pytest.raises(InputError, match="not valid JSON"):
        read_capture(tmp_path)


def test_incomplete_dataset_refused(tmp_path):
    make_capture(tmp_path)
    os.remove(tmp_path / COMPLETE_FILE)
    with pytest.raises(InputError, match="incomplete dataset"):
        read_capture(tmp_path)


@pytest.mark.parametrize("kind", ["png", "exr"])
def test_wrong_image_size(tmp_path, kind):
    cap = make_capture(tmp_path)
    p = cap.frame_path("smile", "right", kind)
    img = np.zeros((H + 1, W, 3), np.float32)
    write_png(p, img.astype(np.uint8)) if kind == "png" else write_exr(p, img)
    with pytest.raises(InputError, match=f"frames.smile.right.{kind}: .*expected {W}x{H} pixels "
                                         f"\\(cameras.right\\), got {W}x{H + 1}"):
        read_capture(tmp_path)


def test_corrupt_png(tmp_path):
    cap = make_capture(tmp_path)
    cap.frame_path("neutral", "center", "png").write_bytes(b"hello")
    with pytest.raises(InputError, match="not a PNG file"):
        read_capture(tmp_path)


def test_reader_has_no_truth_access():
    import inspect

    import facedetail.formats.capture_format as cf
    src = inspect.getsource(cf)
    assert "truth" not in src.replace("ground truth folder", ""), \
        "the capture reader must not know the truth folder"


def test_held_out_expressions_are_readable_but_not_prototypes(tmp_path):
    from facedetail.formats.capture_format import frame_files, write_capture
    cap = make_capture(tmp_path, expressions=("neutral", "smile", "novel"))
    cap.expressions = ["neutral", "smile"]
    cap.frames = frame_files(["neutral", "smile", "novel"])
    cap.extra = {"held_out": {"expressions": ["novel"], "frames": frame_files(["novel"])}}
    write_capture(cap)
    back = read_capture(tmp_path)
    assert back.expressions == ["neutral", "smile"] and back.held_out == ["novel"]
    assert back.all_expressions == ["neutral", "smile", "novel"]
    assert back.load_image("novel", "left", "png").shape == (H, W, 3)


@pytest.mark.parametrize("value,words", [("../labels.png", "inside the dataset"),
                                         ("labels.png", "file not found"), (7, "expected a non-empty string")])
def test_bad_template_labels_are_named(tmp_path, value, words):
    make_capture(tmp_path)
    doc = json.loads((tmp_path / "capture.json").read_text())
    doc["extra"] = {"generic_head_labels": value}
    (tmp_path / "capture.json").write_text(json.dumps(doc))
    with pytest.raises(InputError) as info:
        read_capture(tmp_path)
    assert "extra.generic_head_labels: " in str(info.value) and words in str(info.value)


def test_held_out_clash_with_prototypes_is_named(tmp_path):
    make_capture(tmp_path)
    doc = json.loads((tmp_path / "capture.json").read_text())
    doc["extra"] = {"held_out": {"expressions": ["smile"], "frames": {}}}
    (tmp_path / "capture.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="extra.held_out.expressions: expected names unique"):
        read_capture(tmp_path)
