"""Identities: a human-proportioned head from the seed, reproducible, and seeds that differ."""

import numpy as np
import pytest
from head_common import tiny_head

from facedetail.errors import InputError
from synthetic_capture.head import anatomy, make_head
from synthetic_capture.head.identity import sample_identity


def test_same_seed_gives_identical_bytes():
    a, b = make_head(3, "tiny"), make_head(3, "tiny")
    assert a.neutral_vertices.tobytes() == b.neutral_vertices.tobytes()
    assert a.faces.tobytes() == b.faces.tobytes() and a.uv.tobytes() == b.uv.tobytes()
    ctr = {"lip_corner_puller": 0.8, "cheek_raiser": 0.6}
    ga, gb = a.geometry(ctr), b.geometry(ctr)
    assert ga.detailed.tobytes() == gb.detailed.tobytes()
    assert ga.normals_detailed_uv.tobytes() == gb.normals_detailed_uv.tobytes()
    assert ga.height_uv.tobytes() == gb.height_uv.tobytes()
    assert a.albedo().tobytes() == b.albedo().tobytes()
    assert a.labels.tobytes() == b.labels.tobytes()


def test_head_has_human_proportions():
    from synthetic_capture.head import coords
    h = tiny_head(0)
    P = h.neutral_vertices
    mx, my = coords.u_to_x(h.uv[:, 0]), coords.v_to_y(h.uv[:, 1])
    ears = anatomy.ear_rho(mx, my, h.identity.ear_size) < anatomy.EAR_REACH
    width = np.ptp(P[~ears, 0])                                     # the skull, without the ears
    height = P[:, 1].max() - P[h.face_vertex_mask, 1].min()        # crown to chin
    depth = np.ptp(P[:, 2])
    assert 135 < width < 165, width           # head breadth ~ 140-160 mm
    assert 12 < np.ptp(P[:, 0]) - width < 50, np.ptp(P[:, 0]) - width     # the ears stand out
    assert 200 < height < 250, height         # vertex to chin ~ 210-240 mm
    assert 170 < depth < 225, depth           # glabella-opisthocranion ~ 180-200 mm plus the nose
    front = P[:, 2].argmax()
    assert abs(P[front, 0]) < 3 and -35 < P[front, 1] < -5, P[front]   # the nose tip is the front
    assert 95 < P[front, 2] < 125, P[front]


def test_face_has_eyes_nose_mouth_where_expected():
    h = tiny_head(0)
    ident = h.identity
    # the eyeballs bulge out of the sockets: the cornea is in front of the lid skin beside it
    x = np.array([37.5, 37.5, 62.0, 75.0])
    y = np.array([4.7, 4.7, 15.0, 5.0])
    r = anatomy.bone_radius(x, y, ident) + anatomy.soft_thickness(x, y, ident)
    assert r[0] > r[3], r                      # cornea ahead of the temple at the same height
    # the nose stands out of the face, the lips out of the philtrum line, the chin ahead of the
    # groove under the lip
    mid = anatomy.neutral_positions(np.zeros(4), np.array([-20.0, -45.0, -71.5, -82.0]), ident)
    cheek = anatomy.neutral_positions(np.array([35.0]), np.array([-20.0]), ident)
    assert mid[0, 2] - cheek[0, 2] > 15                          # nose tip ahead of the cheek
    assert mid[3, 2] > mid[2, 2]                                 # chin ahead of the mentolabial groove


def test_two_identities_are_clearly_different():
    f, m = tiny_head(0), tiny_head(1)
    assert f.identity.masculinity < 0.4 < 0.6 < m.identity.masculinity
    d = np.linalg.norm(f.neutral_vertices - m.neutral_vertices, axis=1)[f.face_vertex_mask]
    assert np.sqrt(np.mean(d ** 2)) > 2.0, np.sqrt(np.mean(d ** 2))     # shape (mm)
    bf, bm = f.albedo_layers["base"][0, 0], m.albedo_layers["base"][0, 0]
    assert f.identity.melanin != m.identity.melanin
    assert np.abs(bf - bm).max() > 0.02                                   # skin tone
    assert f.identity.age != m.identity.age                               # how readily it wrinkles


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True])
def test_bad_seed_is_an_input_error(seed):
    with pytest.raises(InputError, match="seed"):
        make_head(seed, "tiny")


def test_unknown_resolution_is_an_input_error():
    with pytest.raises(InputError, match="resolution"):
        make_head(0, "huge")


def test_identity_parameters_come_from_the_seed_only():
    assert sample_identity(7) == sample_identity(7)
    assert sample_identity(7) != sample_identity(8)


def test_shape_does_not_depend_on_which_points_are_evaluated_together():
    # the anatomy evaluates local features only near them; the result must not depend on the
    # batch (the mesh and the texel grid are evaluated in different batches)
    # (the whole surface: the ears, the neck and its cut, the crown)
    from synthetic_capture.head import coords
    ident = sample_identity(0)
    rng = np.random.default_rng(5)
    x = rng.uniform(-np.pi * coords.R0, np.pi * coords.R0, 50_000)
    y = rng.uniform(coords.R0 * coords.PHI_MIN, coords.R0 * coords.PHI_MAX, 50_000)
    for fn in (anatomy.bone_radius, anatomy.soft_thickness):
        full = fn(x, y, ident)
        single = np.array([fn(x[k:k + 1], y[k:k + 1], ident)[0] for k in range(0, 50_000, 97)])
        chunks = np.concatenate([fn(x[i:i + 613], y[i:i + 613], ident) for i in range(0, 50_000, 613)])
        assert np.abs(single - full[::97]).max() < 1e-5, fn.__name__
        assert np.abs(chunks - full).max() < 1e-5, fn.__name__
