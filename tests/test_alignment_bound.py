"""validation.scoring.alignment_bound on a plane whose UV layout slid by a known field."""

import numpy as np

from validation.scoring.alignment_bound import placement, realign

T, H = 64, 0.5          # texels a side, mm a texel


def _plane(shift):
    """(T, T, 3) points of the plane z = 0 at texel (i, j) + shift(i, j) (texels, (dx, dy))."""
    i, j = np.mgrid[0:T, 0:T].astype(np.float64)
    dx, dy = shift(i, j)
    return np.stack([(j + dx) * H, (i + dy) * H, np.zeros_like(i)], -1)


def _slide(i, j):
    """A smooth slide of up to 2.2 texels: the head's texel (i, j) sits on the true (i, j) + it."""
    return 1.2 + np.sin(i / 9.0), -0.7 + 0.5 * np.cos(j / 11.0)


def test_the_flow_finds_each_texels_true_point_on_a_slid_plane():
    true = _plane(lambda i, j: (0 * i, 0 * j))
    head = _plane(_slide)
    normal = np.broadcast_to([0.0, 0.0, 1.0], true.shape)
    ok = np.ones((T, T), bool)
    p = placement(head, ok, true, normal, ok)
    inner = np.zeros((T, T), bool)
    inner[4:-4, 4:-4] = True
    # closed form: s + slide(s) = t, solved by fixed-point iteration
    i, j = np.mgrid[0:T, 0:T].astype(np.float64)
    si, sj = i.copy(), j.copy()
    for _ in range(50):
        dx, dy = _slide(si, sj)
        sj, si = j - dx, i - dy
    np.testing.assert_allclose(p.flow[..., 0][inner], (sj - j)[inner], atol=0.02)
    np.testing.assert_allclose(p.flow[..., 1][inner], (si - i)[inner], atol=0.02)
    dx, dy = _slide(i, j)
    np.testing.assert_allclose(p.tangential_mm[inner], (np.hypot(dx, dy) * H)[inner], rtol=1e-9)
    np.testing.assert_allclose(p.normal_mm[inner], 0.0, atol=1e-12)


def test_realign_puts_a_map_of_the_surface_back_on_its_true_texels():
    """A map that is a function of the surface point, sampled through the slid head, comes back
    equal to the same function sampled at the true texels (measured: 1.77 deg off before,
    at most 0.06 deg after)."""
    true = _plane(lambda i, j: (0 * i, 0 * j))
    head = _plane(_slide)

    def field(P):                          # a smooth normal field over the plane
        n = np.stack([0.3 * np.sin(P[..., 0] / 3.0), 0.2 * np.cos(P[..., 1] / 4.0),
                      np.ones(P.shape[:2])], -1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    ok = np.ones((T, T), bool)
    p = placement(head, ok, true, np.broadcast_to([0.0, 0.0, 1.0], true.shape), ok)
    n, valid = realign(field(head).astype(np.float32), ok, p)
    want = field(true)
    inner = valid.copy()
    inner[:4] = inner[-4:] = False
    inner[:, :4] = inner[:, -4:] = False
    before = np.degrees(np.arccos(np.clip(np.sum(field(head) * want, -1), -1, 1)))[inner]
    after = np.degrees(np.arccos(np.clip(np.sum(n * want, -1), -1, 1)))[inner]
    assert inner.sum() > 0.7 * T * T
    assert np.median(before) > 1.0 and after.max() < 0.1 * np.median(before)
