"""Rig configs: the presets are thesis-like, TOML overrides merge, bad configs fail naming the
field, before anything is written or rendered."""

import math
from pathlib import Path

import numpy as np
import pytest

from facedetail.errors import InputError
from facedetail.formats.images import write_png
from synthetic_capture.capture import run_capture
from synthetic_capture.rig import analytic
from synthetic_capture.rig.config import FACE_POINT_MM, load_config


def test_default_preset_is_close_to_the_thesis_rig():
    cfg = load_config("default")
    cams = cfg.cameras_cv()
    for v, cam in cams.items():
        assert (cam.width, cam.height) == (1024, 1024)
        assert 550 < np.linalg.norm(cam.centre_mm - FACE_POINT_MM) < 650
    centre_dir = cams["center"].forward
    for v, sign in (("left", -1), ("right", 1)):
        ang = math.degrees(math.acos(np.clip(cams[v].forward @ centre_dir, -1, 1)))
        assert 17 < ang < 23
        assert np.sign(cams[v].centre_mm[0]) == sign  # left = world -X, the photographer's left
    light = np.asarray(cfg.light.position_mm)
    c = cams["center"].centre_mm
    assert light[1] > c[1] + 50 and abs(light[0] - c[0]) > 50  # above and beside
    assert np.linalg.norm(light - c) < 300
    assert cfg.reflectance.model == "lambert" and cfg.sensor.bits == 8
    tiny = load_config("tiny")
    # 256 px, not ~112: at the tiny preset's size the 3.5 mm markers must still span ~7 px to
    # be found and triangulated (at 112 px and 25 degrees they cover under 2 px)
    assert tiny.cameras["left"].width == 256 and tiny.render.spp <= 4


def test_toml_overrides_merge_field_by_field(tmp_path):
    p = tmp_path / "rig.toml"
    p.write_text('ambient = 0.0\n[cameras.left]\nwidth = 64\n[reflectance]\nmodel = "specular"\n'
                 '[sensor]\nread_noise_e = 2.5\n')
    cfg = load_config("tiny", p)
    assert cfg.cameras["left"].width == 64 and cfg.cameras["left"].height == 256
    assert cfg.cameras["right"].width == 256
    assert cfg.ambient == 0.0 and cfg.reflectance.model == "specular"
    assert cfg.sensor.read_noise_e == 2.5 and cfg.sensor.full_well_e == 20000


BAD = [
    # (TOML, field named in the message, words in the message)
    ('[cameras.left]\ntarget_mm = [-2000.0, 0.0, 600.0]\n', "cameras.left.target_mm",
     "looks away from the head"),
    ('[cameras.right]\ntarget_mm = [205.0, 0.0, 1200.0]\n', "cameras.right.target_mm",
     "looks away from the head"),
    ('[light]\nposition_mm = [100.0, 150.0, -500.0]\ntarget_mm = [0.0, 0.0, 0.0]\n',
     "light.position_mm", "behind the head"),
    ('[cameras.center]\nwidth = 0\n', "cameras.center.width", "integer >= 1"),
    ('[reflectance]\nmodel = "phong"\n', "reflectance.model", "lambert, specular, soft"),
    ('[light]\ntarget_mm = [600.0, 0.0, 80.0]\n', "light.target_mm", "does not light the face"),
    ('[light]\npattern = "missing.png"\n', "light.pattern", "file not found"),
    ('[cameras.left]\nfvo_deg = 20\n', "cameras.left.fvo_deg", "unknown field"),
    ('[sensor]\nbits = 12\n', "sensor.bits", "one of 8, 16"),
    ('[render]\nspp = 0\n', "render.spp", ">= 1"),
    ('[cameras.left]\nposition_mm = [0, 0, 50]\n', "cameras.left.position_mm", "inside the head"),
    ('ambient = -1\n', "ambient", ">= 0"),
    ('[light]\nintensity = 0\n', "light.intensity", "> 0"),
    ('[cameras]\nleft = 3\n', "cameras.left", "expected a table"),
]


@pytest.mark.parametrize("toml,field,words", BAD)
def test_bad_config_names_the_field_and_writes_nothing(tmp_path, toml, field, words):
    p = tmp_path / "rig.toml"
    p.write_text(toml)
    with pytest.raises(InputError) as err:
        load_config("tiny", p)
    msg = str(err.value)
    assert msg.startswith(f"{p}: {field}: "), msg
    assert words in msg, msg
    out = tmp_path / "dataset"
    with pytest.raises(InputError):
        run_capture(out, preset="tiny", config=p, heads=analytic)
    assert not out.exists()  # failed before anything was written (or rendered)


def test_pattern_file_is_loaded_relative_to_the_toml(tmp_path):
    write_png(tmp_path / "stripes.png", np.full((8, 8, 3), 128, np.uint8))
    p = tmp_path / "rig.toml"
    p.write_text('[light]\npattern = "stripes.png"\n')
    cfg = load_config("tiny", p)
    assert Path(cfg.light.pattern) == (tmp_path / "stripes.png").resolve()
    (tmp_path / "broken.png").write_bytes(b"not a png")
    p.write_text('[light]\npattern = "broken.png"\n')
    with pytest.raises(InputError, match="light.pattern"):
        load_config("tiny", p)


def test_unknown_preset_and_bad_toml(tmp_path):
    with pytest.raises(InputError, match="--preset"):
        load_config("huge")
    p = tmp_path / "rig.toml"
    p.write_text("[cameras\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_config("tiny", p)
