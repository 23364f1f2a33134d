"""Scan density at the default resolution: edges at most 0.5 mm over the face, for the neutral
and every prototype expression, for both preset identities. (Builds the default mesh: ~15 s the
first time, then cached.)"""

import numpy as np
import pytest

import head_common  # noqa: F401  (test cache location)

from synthetic_capture.head import PRESETS, expressions, make_head


def _longest_face_edge(head, P):
    f = head.faces[head.face_vertex_mask[head.faces].all(axis=1)]
    e = np.concatenate([P[f[:, 1]] - P[f[:, 0]], P[f[:, 2]] - P[f[:, 1]], P[f[:, 0]] - P[f[:, 2]]])
    return float(np.sqrt(np.max(np.einsum("ij,ij->i", e, e))))


@pytest.mark.parametrize("seed", PRESETS["default"].identities)
def test_default_face_edges_are_at_most_half_a_millimetre(seed):
    h = make_head(seed, "default")
    assert 150_000 <= len(h.uv) <= 1_000_000
    # the wrinkle-free mesh of each expression (what head.geometry(ctr).smooth is, without the
    # normals and wrinkles it also computes)
    worst = {name: _longest_face_edge(h, expressions.positions(h._rest, ctr, h.identity) * h.scale)
             for name, ctr in PRESETS["default"].expressions.items()}
    assert max(worst.values()) <= 0.5, {k: round(v, 3) for k, v in worst.items() if v > 0.5}
    # the face region really is the face: ear to ear, hairline to chin
    P = h.neutral_vertices[h.face_vertex_mask]
    assert np.ptp(P[:, 0]) > 130 and np.ptp(P[:, 1]) > 170
