"""The camera's sensor: from rendered radiance to what a camera delivers.

    v      = exposure · L                            linear value, 1.0 = full well
    e      = Poisson(v · full_well) + N(0, read²)    electrons (photon noise optional)
    v'     = clip(e / full_well, 0, 1)
    code   = round(curve(v') · (2^bits − 1))         curve: sRGB (colour-science) or linear,
                                                     found among the curve's code thresholds

The linear EXR of a frame is ``exposure · L`` (before noise, unclipped); the PNG is ``code``.
Noise is drawn from a Generator derived from (seed, expression index, view index) alone, so a
view rendered after a resume gets the same noise as in an uninterrupted run.
"""

from __future__ import annotations

import warnings
from functools import lru_cache

import numpy as np

from .config import SensorConfig


def view_seed_sequence(seed: int, expression_index: int, view_index: int) -> np.random.SeedSequence:
    """The seed sequence of one view (independent of which other views were rendered)."""
    return np.random.SeedSequence([int(seed), int(expression_index), int(view_index)])


def view_rng(seed: int, expression_index: int, view_index: int) -> np.random.Generator:
    """The sensor-noise Generator of one view."""
    return np.random.default_rng(view_seed_sequence(seed, expression_index, view_index))


def render_seed(seed: int, expression_index: int, view_index: int) -> int:
    """Mitsuba's sampler seed for one view (uint32), from a sequence apart from the noise's."""
    ss = np.random.SeedSequence([int(seed), int(expression_index), int(view_index), 1])
    return int(ss.generate_state(1, np.uint32)[0])


def exposed(radiance: np.ndarray, cfg: SensorConfig) -> np.ndarray:
    """Linear sensor value before noise: exposure · radiance, (H, W, 3) float32."""
    return (np.asarray(radiance, np.float32) * np.float32(cfg.exposure)).astype(np.float32)


def _colour():
    with warnings.catch_warnings():  # colour warns that matplotlib is absent
        warnings.simplefilter("ignore")
        import colour
    return colour


def encode(v: np.ndarray, curve: str) -> np.ndarray:
    """Apply the output curve to linear values in [0, 1] (sRGB via colour-science)."""
    if curve == "linear":
        return np.asarray(v, np.float64)
    return np.asarray(_colour().cctf_encoding(np.asarray(v, np.float64), function="sRGB"))


@lru_cache(maxsize=None)
def code_thresholds(curve: str, bits: int) -> np.ndarray:
    """(2^bits − 1,) float64: the linear value where the code steps from k to k + 1, i.e. where
    curve(v) = (k + 1/2) / (2^bits − 1) (the curve's inverse, via colour-science for sRGB)."""
    top = (1 << bits) - 1
    mid = (np.arange(top, dtype=np.float64) + 0.5) / top
    if curve == "linear":
        return mid
    return np.asarray(_colour().cctf_decoding(mid, function="sRGB"), np.float64)


def quantise(v: np.ndarray, curve: str, bits: int) -> np.ndarray:
    """round(curve(v) · (2^bits − 1)) for linear v in [0, 1], as the index of v among the code
    thresholds (the curve is increasing, so this equals encoding then rounding, without
    evaluating the curve per pixel). Returns uint8 (bits = 8) or uint16."""
    code = np.searchsorted(code_thresholds(curve, bits), v, side="right")
    return code.astype(np.uint8 if bits == 8 else np.uint16)


def digitise(radiance: np.ndarray, cfg: SensorConfig, rng: np.random.Generator) -> np.ndarray:
    """The camera's image: (H, W, 3) uint8 (bits = 8) or uint16 (bits = 16).

    radiance : (H, W, 3) float32 linear radiance; rng : the view's Generator.
    """
    electrons = np.maximum(exposed(radiance, cfg).astype(np.float64), 0.0) * cfg.full_well_e
    if cfg.photon_noise:
        electrons = rng.poisson(electrons).astype(np.float64)
    if cfg.read_noise_e > 0:
        electrons = electrons + rng.normal(0.0, cfg.read_noise_e, electrons.shape)
    return quantise(electrons / cfg.full_well_e, cfg.curve, cfg.bits)
