"""Sato's tubeness with short kernels against scikit-image's ``sato`` (the independent reference)
and on an analytic ridge."""

import numpy as np
import pytest
from scipy import ndimage
from skimage.filters import sato

from facedetail.acquisition.ridges import sato_tubeness


@pytest.mark.parametrize("black", [False, True])
@pytest.mark.parametrize("sigmas", [(1.0, 2.0), (0.8,), (1.5, 3.0)])
def test_matches_scikit_image(black, sigmas):
    rng = np.random.default_rng(3)
    field = ndimage.gaussian_filter(rng.standard_normal((90, 130)), 1.5).astype(np.float32)
    ours = sato_tubeness(field, sigmas, black_ridges=black)
    ref = sato(field, sigmas=list(sigmas), black_ridges=black, mode="reflect")
    assert ours.dtype == np.float32 and ours.shape == field.shape
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-6 * np.abs(ref).max())


def test_a_gaussian_ridge_peaks_on_its_crest():
    """A bright Gaussian line of width s: at the scale sigma = s the response on the crest is
    sigma² |f''| of the line blurred to sqrt(s² + sigma²), i.e. A s sigma² / (s² + sigma²)^1.5."""
    s, amp = 2.0, 1.0
    x = np.arange(101, dtype=np.float64) - 50
    line = amp * np.exp(-x ** 2 / (2 * s ** 2))
    field = np.tile(line, (60, 1)).astype(np.float32)
    resp = sato_tubeness(field, (s,))
    crest = resp[30, 50]
    assert np.argmax(resp[30]) == 50
    np.testing.assert_allclose(crest, amp * s * s ** 2 / (2 * s ** 2) ** 1.5, rtol=1e-3)
    assert sato_tubeness(field, (s,), black_ridges=True)[30, 50] == 0   # a crest is no valley


def test_rejects_a_non_2d_field():
    with pytest.raises(ValueError, match="expected a 2-D field"):
        sato_tubeness(np.zeros((4, 4, 3)))
