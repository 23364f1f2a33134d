"""Scan density at the default resolution: edges at most 0.5 mm over the face, for the neutral
and every prototype expression, for both preset identities. (Builds the default mesh: ~15 s the
first time, then cached.)"""

import head_common  # noqa: F401  (test cache location)
import numpy as np
import pytest

from synthetic_capture.head import PRESETS, expressions, make_head


def _face_edges(head):
    """Vertex pairs (E, 2) of the edges of the faces that lie in the face region."""
    m = head.face_vertex_mask
    f = head.faces[m[head.faces[:, 0]] & m[head.faces[:, 1]] & m[head.faces[:, 2]]]
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    key = np.unique(e[:, 0] * len(head.uv) + e[:, 1])
    return np.stack([key // len(head.uv), key % len(head.uv)], 1)


def _longest(P, e):
    d = P[e[:, 0]] - P[e[:, 1]]
    return float(np.sqrt(np.max(d[:, 0] ** 2 + d[:, 1] ** 2 + d[:, 2] ** 2)))


@pytest.mark.parametrize("seed", PRESETS["default"].identities)
def test_default_face_edges_are_at_most_half_a_millimetre(seed):
    h = make_head(seed, "default")
    assert 150_000 <= len(h.uv) <= 1_000_000
    # the wrinkle-free mesh of each expression (what head.geometry(ctr).smooth is, without the
    # normals and wrinkles it also computes)
    e = _face_edges(h)
    worst = {name: _longest(expressions.positions(h._rest, ctr, h.identity) * h.scale, e)
             for name, ctr in PRESETS["default"].expressions.items()}
    assert max(worst.values()) <= 0.5, {k: round(v, 3) for k, v in worst.items() if v > 0.5}
    # the face region really is the face: ear to ear, hairline to chin
    P = h.neutral_vertices[h.face_vertex_mask]
    assert np.ptp(P[:, 0]) > 130 and np.ptp(P[:, 1]) > 170
