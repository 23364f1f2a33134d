"""facedetail.geometry.vectors against NumPy's norm."""

import numpy as np

from facedetail.geometry.vectors import lengths, unit


def test_lengths_and_unit_vectors_agree_with_numpy_to_an_ulp():
    v = np.random.default_rng(3).normal(size=(8, 32, 3)) * 10.0 ** np.arange(-3, 5)[:, None, None]
    ref = np.linalg.norm(v, axis=-1)
    np.testing.assert_allclose(lengths(v), ref, rtol=4e-16, atol=0)
    u = unit(v)
    np.testing.assert_allclose(np.linalg.norm(u, axis=-1), 1.0, rtol=4e-16)
    np.testing.assert_allclose(u, v / ref[..., None], rtol=1e-15, atol=1e-300)
    v32 = v.astype(np.float32)
    assert lengths(v32).dtype == np.float32 and unit(v32).dtype == np.float32
    np.testing.assert_allclose(lengths(v32), np.linalg.norm(v32, axis=-1), rtol=2e-7)


def test_a_zero_vector_stays_zero_and_the_floor_is_the_callers():
    v = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [1e-20, 0.0, 0.0]])
    np.testing.assert_array_equal(unit(v)[0], 0.0)
    np.testing.assert_allclose(unit(v)[1], [0.6, 0.8, 0.0])
    assert unit(v)[2, 0] == 1e-20 / 1e-12           # below the default floor: not normalised
    assert unit(v, 1e-300)[2, 0] == 1.0
