"""The sensor model: sRGB curve (colour-science vs facedetail's own), noise statistics against
Poisson and Gaussian laws, quantisation, clipping, and per-view seeding."""

import numpy as np

from facedetail.formats.images import linear_to_srgb
from synthetic_capture.rig.config import SensorConfig
from synthetic_capture.rig.sensor import digitise, encode, exposed, render_seed, view_rng


def test_srgb_curve_matches_an_independent_implementation():
    v = np.linspace(0, 1, 10001)
    assert np.abs(encode(v, "srgb") - linear_to_srgb(v)).max() < 1e-6
    assert np.array_equal(encode(v, "linear"), v)


def test_noise_free_quantisation_and_clipping():
    cfg = SensorConfig(exposure=2.0, photon_noise=False, read_noise_e=0.0)
    L = np.linspace(0, 0.7, 3 * 64 * 64).reshape(64, 64, 3).astype(np.float32)
    code = digitise(L, cfg, np.random.default_rng(0))
    v = np.clip(2.0 * L.astype(np.float64), 0, 1)
    assert code.dtype == np.uint8
    want = np.rint(linear_to_srgb(v).astype(np.float64) * 255).astype(np.uint8)
    assert np.array_equal(code, want)
    assert code.max() == 255 and (L * 2 > 1).any()  # clipped at full well
    assert np.array_equal(exposed(L, cfg), (L * np.float32(2.0)))


def test_quantising_by_thresholds_equals_encoding_then_rounding():
    """quantise() finds codes among the curve's thresholds; the result must be the textbook
    round(curve(v) * top), for 8 and 16 bits, both curves, and values next to every step."""
    from synthetic_capture.rig.sensor import code_thresholds, quantise
    rng = np.random.default_rng(1)
    for curve in ("srgb", "linear"):
        for bits in (8, 16):
            top = (1 << bits) - 1
            t = code_thresholds(curve, bits)
            v = np.concatenate([rng.random(200_000), [0.0, 1.0], t * (1 - 1e-9), t * (1 + 1e-9)])
            v = np.clip(v, 0, 1)
            want = np.rint(np.clip(encode(v, curve), 0, 1) * top)
            got = quantise(v, curve, bits)
            assert got.dtype == (np.uint8 if bits == 8 else np.uint16)
            assert np.array_equal(got, want), (curve, bits, int((got != want).sum()))


def test_photon_noise_is_poisson_and_read_noise_gaussian():
    H = W = 256
    level = 0.3
    fw = 400.0  # small full well: visible noise, and Poisson differs from a Gaussian fit
    L = np.full((H, W, 3), level, np.float32)
    lin = dict(curve="linear", bits=16, full_well_e=fw)
    code = digitise(L, SensorConfig(photon_noise=True, read_noise_e=0.0, **lin),
                    np.random.default_rng(1)).astype(np.float64) / 65535 * fw
    # electrons ~ Poisson(λ = 120): mean λ and variance λ
    assert abs(code.mean() / (level * fw) - 1) < 0.005
    assert abs(code.var() / (level * fw) - 1) < 0.03
    code = digitise(L, SensorConfig(photon_noise=False, read_noise_e=7.0, **lin),
                    np.random.default_rng(2)).astype(np.float64) / 65535 * fw
    assert abs(code.std() / 7.0 - 1) < 0.03
    assert abs(code.mean() - level * fw) < 0.1


def test_views_have_their_own_reproducible_streams():
    a = view_rng(5, 2, 1).random(4)
    assert np.array_equal(a, view_rng(5, 2, 1).random(4))
    assert not np.array_equal(a, view_rng(5, 2, 0).random(4))
    assert not np.array_equal(a, view_rng(5, 1, 2).random(4))
    assert not np.array_equal(a, view_rng(6, 2, 1).random(4))
    seeds = {render_seed(5, e, v) for e in range(4) for v in range(3)}
    assert len(seeds) == 12 and all(0 <= s < 2 ** 32 for s in seeds)
