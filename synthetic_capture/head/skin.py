"""Skin colour from a two-layer chromophore model, converted to linear sRGB with colour-science.

Epidermis: melanin volume fraction f_mel over a baseline tissue absorption, thickness 80 um; the
light crosses it twice, and it reflects a flat 4.5 % by itself. Dermis: blood volume fraction f_blood at oxygen saturation S, a
semi-infinite scattering layer whose diffuse reflectance is Kubelka-Munk's R = 1 + K/S -
sqrt((K/S)^2 + 2 K/S) with K = 2 mu_a and S = mu_s'. Coefficients from S. Jacques, "Optical
properties of biological tissues: a review" (2013): melanin mu_a = 6.6e11 lambda^-3.33 /cm,
baseline 0.244 + 85.3 exp(-(lambda - 154) / 66.2) /cm, dermal mu_s' = 2e5 lambda^-1.5 +
2e12 lambda^-4 /cm (lambda in nm); haemoglobin molar extinction from S. Prahl's tabulation
(coarsely sampled here), 150 g/l, 64 500 g/mol. The reflectance spectrum is integrated under D65
with the CIE 1931 observer and converted to linear sRGB.
"""

from __future__ import annotations

import warnings
from functools import lru_cache

import numpy as np

# (nm, HbO2, Hb) molar extinction coefficients, cm^-1 / M
_HB = np.array([
    (380, 98000, 62000), (400, 266232, 223296), (410, 466840, 303956), (415, 524280, 357000),
    (420, 480360, 407560), (430, 211880, 528600), (440, 62816, 413280), (450, 39956, 103292),
    (460, 33209, 23388), (470, 26629, 16156), (480, 23684, 14550), (490, 20932, 16684),
    (500, 20932, 20862), (510, 20035, 25773), (520, 24202, 31589), (530, 39956, 39036),
    (540, 53236, 46592), (550, 43016, 53412), (560, 32613, 53788), (570, 44496, 45072),
    (576, 55540, 41000), (580, 50104, 37020), (590, 14400, 28324), (600, 3200, 14677),
    (610, 1506, 9443), (620, 942, 6509), (630, 610, 5148), (640, 442, 4345), (650, 368, 3750),
    (660, 320, 3227), (680, 284, 2000), (700, 290, 1794), (720, 348, 1325), (740, 446, 1115),
    (760, 586, 1548), (780, 710, 1075)], np.float64)
WAVELENGTHS = np.arange(380.0, 781.0, 5.0)
EPIDERMIS_CM = 0.008
R_EPIDERMIS = 0.045          # diffuse reflectance of the epidermis on its own


def _interp_log(x, xp, fp):
    return np.exp(np.interp(x, xp, np.log(fp)))


def reflectance(melanin, blood, oxygenation=0.75, wl: np.ndarray = WAVELENGTHS) -> np.ndarray:
    """Diffuse reflectance spectra (..., len(wl)) for arrays of melanin / blood fractions."""
    mel = np.asarray(melanin, np.float64)[..., None]
    bl = np.asarray(blood, np.float64)[..., None]
    s = np.asarray(oxygenation, np.float64)[..., None]
    mu_mel = 6.6e11 * wl ** -3.33
    mu_base = 0.244 + 85.3 * np.exp(-(wl - 154.0) / 66.2)
    eps = s * _interp_log(wl, _HB[:, 0], _HB[:, 1]) + (1.0 - s) * _interp_log(wl, _HB[:, 0], _HB[:, 2])
    mu_blood = np.log(10.0) * eps * 150.0 / 64500.0
    mu_epi = mel * mu_mel + (1.0 - mel) * mu_base
    t_epi = np.exp(-mu_epi * EPIDERMIS_CM)
    mu_derm = bl * mu_blood + (1.0 - bl) * mu_base
    musp = 2e5 * wl ** -1.5 + 2e12 * wl ** -4.0
    ks = 2.0 * mu_derm / musp
    r_derm = 1.0 + ks - np.sqrt(ks * ks + 2.0 * ks)
    # the epidermis also scatters a little light straight back (grey), which keeps dark skin from
    # turning orange; layers combined as in Kubelka-Munk
    return R_EPIDERMIS + t_epi * t_epi * r_derm * (1.0 - R_EPIDERMIS) ** 2 / (1.0 - R_EPIDERMIS * r_derm)


@lru_cache(maxsize=1)
def _colorimetry():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # colour-science warns that matplotlib is missing
        import colour
    shape = colour.SpectralShape(float(WAVELENGTHS[0]), float(WAVELENGTHS[-1]), 5.0)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(shape)
    ill = colour.SDS_ILLUMINANTS["D65"].copy().align(shape)
    return colour, shape, cmfs, ill


def spectra_to_linear_srgb(R: np.ndarray) -> np.ndarray:
    """Reflectance spectra (N, len(WAVELENGTHS)) -> linear sRGB (N, 3) under D65."""
    colour, shape, cmfs, ill = _colorimetry()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        XYZ = colour.msds_to_XYZ(np.atleast_2d(R), cmfs, ill, method="Integration", shape=shape) / 100.0
        rgb = colour.XYZ_to_RGB(XYZ, colour.RGB_COLOURSPACES["sRGB"], apply_cctf_encoding=False)
    return np.asarray(rgb, np.float64).reshape(-1, 3)


def skin_rgb(melanin, blood, oxygenation=0.75) -> np.ndarray:
    """Linear sRGB albedo (..., 3) of skin with these chromophore fractions."""
    mel = np.asarray(melanin, np.float64)
    shape = np.broadcast_shapes(mel.shape, np.shape(blood), np.shape(oxygenation))
    R = reflectance(np.broadcast_to(mel, shape), np.broadcast_to(blood, shape),
                    np.broadcast_to(oxygenation, shape))
    return np.clip(spectra_to_linear_srgb(R.reshape(-1, R.shape[-1])), 0.0, 1.0).reshape(shape + (3,))


class SkinLUT:
    """Bilinear table of skin_rgb over (melanin, blood) around an identity's values, so that
    regional variation, freckles and scars can change the chromophores per texel cheaply."""

    def __init__(self, melanin: float, blood: float, oxygenation: float, n: int = 9):
        self.m = np.linspace(max(melanin * 0.3, 0.003), min(melanin * 2.5 + 0.05, 0.6), n)
        self.b = np.linspace(max(blood * 0.2, 0.002), min(blood * 4.0, 0.2), n)
        M, B = np.meshgrid(self.m, self.b, indexing="ij")
        self.rgb = skin_rgb(M, B, oxygenation)                       # (n, n, 3)
        self._flat = self.rgb.reshape(n * n, 3).astype(np.float32)

    def __call__(self, melanin: np.ndarray, blood: np.ndarray) -> np.ndarray:
        """Linear sRGB (..., 3) for chromophore fractions (...) (clamped to the table)."""
        n = len(self.m)
        fm = np.clip((np.asarray(melanin) - self.m[0]) / (self.m[1] - self.m[0]), 0.0, n - 1)
        fb = np.clip((np.asarray(blood) - self.b[0]) / (self.b[1] - self.b[0]), 0.0, n - 1)
        i = np.minimum(fm.astype(np.int64), n - 2)
        j = np.minimum(fb.astype(np.int64), n - 2)
        a, c = (fm - i).astype(np.float32)[..., None], (fb - j).astype(np.float32)[..., None]
        k = i * n + j
        t = self._flat
        return ((t[k] * (1 - c) + t[k + 1] * c) * (1 - a) + (t[k + n] * (1 - c) + t[k + n + 1] * c) * a)
