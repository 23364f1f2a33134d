import numpy as np
import pytest

from facedetail.acquisition.ndm import normal_difference_map
from facedetail.errors import InputError


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_difference_is_raw_and_adds_back():
    rng = np.random.default_rng(0)
    neu = _unit(rng.normal(size=(6, 7, 3)) + [0, 0, -3]).astype(np.float32)
    exp = _unit(rng.normal(size=(6, 7, 3)) + [0, 0, -3]).astype(np.float32)
    ndm, valid = normal_difference_map(exp, np.ones((6, 7), bool), neu, np.ones((6, 7), bool))
    assert ndm.dtype == np.float32 and valid.all()
    assert np.allclose(neu + ndm, exp, atol=1e-6)          # NM_neu + NDM = NM_exp
    assert not np.allclose(np.linalg.norm(ndm, axis=2), 1.0)  # not renormalised


def test_validity_is_the_intersection_and_nan_is_invalid():
    n = np.zeros((4, 4, 3), np.float32)
    n[..., 2] = -1
    exp = n.copy()
    exp[0, 0] = np.nan
    va = np.ones((4, 4), bool)
    vb = np.ones((4, 4), bool)
    va[1, 1] = False
    vb[2, 2] = False
    ndm, valid = normal_difference_map(exp, va, n, vb)
    assert not valid[0, 0] and not valid[1, 1] and not valid[2, 2] and valid.sum() == 13
    assert np.all(ndm[~valid] == 0) and np.all(np.isfinite(ndm))


@pytest.mark.parametrize("shapes, match", [
    (((4, 4, 3), (4, 4), (4, 5, 3), (4, 4)), "align"),
    (((4, 4), (4, 4), (4, 4), (4, 4)), "nm_exp"),
    (((4, 4, 3), (4, 3), (4, 4, 3), (4, 4)), "valid_exp"),
])
def test_bad_shapes(shapes, match):
    a, va, b, vb = shapes
    with pytest.raises(InputError, match=match):
        normal_difference_map(np.zeros(a), np.ones(va, bool), np.zeros(b), np.ones(vb, bool))
