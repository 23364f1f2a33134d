"""Skin albedo: separately labelled layers, a physically based base tone, region labels."""

import numpy as np
import pytest
from head_common import face_texels, tiny_head

from facedetail.errors import InputError
from synthetic_capture.head import ALBEDO_LAYERS, REGION_CODES, coords
from synthetic_capture.head.skin import reflectance, skin_rgb, spectra_to_linear_srgb


def test_layers_sum_to_the_albedo_and_switch_off_one_by_one():
    h = tiny_head(0)
    T = h.texture_size
    assert tuple(h.albedo_layers) == ALBEDO_LAYERS
    assert set(ALBEDO_LAYERS) >= {"base", "regional", "blemish", "scar", "brow", "lip", "eye", "marker"}
    full = h.albedo()
    assert full.shape == (T, T, 3) and full.dtype == np.float32
    assert full.min() >= 0.0 and full.max() <= 1.0
    total = sum(h.albedo_layers[k].astype(np.float64) for k in ALBEDO_LAYERS)
    assert np.allclose(full, np.clip(total, 0, 1), atol=1e-6)
    for name in ALBEDO_LAYERS[1:]:
        layer = h.albedo_layers[name]
        assert np.abs(layer).max() > 0.01, f"layer {name} is empty"
        off = h.albedo(disable=(name,))
        changed = np.any(np.abs(off - full) > 1e-7, axis=2)
        assert changed.any() and not np.any(changed & ~np.any(layer != 0, axis=2)), name
    # switching off the top layer gives exactly the texture painted below it
    below = sum(h.albedo_layers[k].astype(np.float64) for k in ALBEDO_LAYERS[:-1])
    assert np.allclose(h.albedo(disable=("marker",)), np.clip(below, 0, 1), atol=1e-6)


def test_unknown_layer_is_an_input_error():
    with pytest.raises(InputError, match="disable"):
        tiny_head(0).albedo(disable=("hair",))


def test_colour_science_conversion_and_chromophores():
    # a perfect white reflector under D65 is sRGB white; measured skin colours lie in a plausible
    # range; more melanin is darker, more blood is redder
    white = spectra_to_linear_srgb(np.ones((1, len(reflectance(0.1, 0.02)))))[0]
    assert np.allclose(white, 1.0, atol=2e-3)
    light, dark = skin_rgb(0.02, 0.02), skin_rgb(0.30, 0.02)
    lum = lambda c: c @ np.array([0.2126, 0.7152, 0.0722])
    assert 0.35 < lum(light) < 0.6 and 0.05 < lum(dark) < 0.15
    assert np.all(light[0] > light[1:]) and np.all(dark[0] > dark[1:])     # skin is red-dominant
    mel = np.linspace(0.01, 0.4, 8)
    assert np.all(np.diff(lum(skin_rgb(mel, 0.02))) < 0)
    pale, flushed = skin_rgb(0.05, 0.01), skin_rgb(0.05, 0.06)
    assert flushed[0] / flushed[1] > pale[0] / pale[1]


def test_base_tone_is_the_identity_chromophores():
    h = tiny_head(1)
    i = h.identity
    assert np.allclose(h.albedo_layers["base"][0, 0], skin_rgb(i.melanin, i.blood, i.oxygenation), atol=1e-6)
    assert np.ptp(h.albedo_layers["base"].reshape(-1, 3), axis=0).max() == 0.0     # uniform


def test_regional_variation_reddens_cheeks_nose_and_lips():
    h = tiny_head(0)
    T = h.texture_size
    a = h.albedo(disable=("blemish", "scar", "brow", "lip", "eye", "marker"))

    def at(x, y):
        return a[int(coords.y_to_v(y) * T), int(coords.x_to_u(x) * T)].astype(np.float64)
    forehead, cheek, nose = at(0.0, 65.0), at(40.0, -26.0), at(0.0, -19.0)
    redness = lambda c: c[0] / c[1]
    assert redness(cheek) > redness(forehead) * 1.03 and redness(nose) > redness(forehead) * 1.03


def test_region_labels():
    h = tiny_head(0)
    lab = h.labels
    assert lab.dtype == np.uint8 and lab.shape == (h.texture_size,) * 2
    assert set(np.unique(lab)) <= set(REGION_CODES.values())
    for name in ("skin", "brow", "lip", "eye", "marker", "blemish"):
        assert np.any(lab == REGION_CODES[name]), name
    T = h.texture_size
    # eyes at the fissures, lips at the mouth, the face is mostly skin
    r, c = int(coords.y_to_v(4.7) * T), int(coords.x_to_u(37.5) * T)
    assert lab[r, c] == REGION_CODES["eye"] and lab[r, int(coords.x_to_u(-37.5) * T)] == REGION_CODES["eye"]
    r = int(coords.y_to_v(-52.5) * T)
    assert lab[r, int(coords.x_to_u(5.0) * T)] == REGION_CODES["lip"]
    assert np.mean(lab[face_texels(h)] == REGION_CODES["skin"]) > 0.8
    # blue where the marker label is (more than half covered by the paint)
    blue = h.albedo()[lab == REGION_CODES["marker"]]
    assert np.all(blue[:, 2] > blue[:, 0]) and np.all(blue[:, 2] > blue[:, 1])


def test_template_labels_hold_only_what_a_template_annotates():
    """The generic head's labels: brows, lips and eyes of the average identity; no subject's
    markers, blemishes or scar; the same bytes on every call."""
    from facedetail.formats.capture_format import REGION_CODES
    from synthetic_capture.head import template_labels
    lab = template_labels(256)
    codes = set(np.unique(lab).tolist())
    assert codes == {REGION_CODES[r] for r in ("skin", "brow", "lip", "eye")}
    for r in ("brow", "lip", "eye"):
        assert 0.001 < (lab == REGION_CODES[r]).mean() < 0.05, r
    np.testing.assert_array_equal(lab, template_labels.__wrapped__(256))
