"""Expression controls: FACS-like, smooth coarse motion, the same mesh for every expression."""

import numpy as np
import pytest
from head_common import tiny_head

from facedetail.errors import InputError
from synthetic_capture.head import CONTROLS, FACS, anatomy, coords


def _vertex_near(head, x, y):
    cx, cy = coords.u_to_x(head.uv[:, 0]), coords.v_to_y(head.uv[:, 1])
    return int(np.argmin((cx - x) ** 2 + (cy - y) ** 2))


def test_about_twelve_facs_controls():
    assert 10 <= len(CONTROLS) <= 14
    assert set(FACS) == set(CONTROLS)
    assert {"AU1", "AU2", "AU4", "AU6", "AU12", "AU26"} <= set(FACS.values())


def test_neutral_is_the_neutral_mesh_without_wrinkles():
    h = tiny_head(0)
    g = h.geometry({})
    assert np.array_equal(g.smooth, h.neutral_vertices)
    assert np.array_equal(g.detailed, h.neutral_vertices)
    assert not np.any(g.height) and not np.any(g.height_uv)
    assert np.array_equal(g.normals_detailed_uv, g.normals_smooth_uv)
    # all-zero controls are the neutral too
    assert np.array_equal(h.geometry({c: 0.0 for c in CONTROLS}).detailed, h.neutral_vertices)


@pytest.mark.parametrize("control", CONTROLS)
def test_each_control_moves_the_skin_smoothly_without_folding(control):
    h = tiny_head(0)
    g = h.geometry({control: 1.0})
    d = np.linalg.norm(g.smooth - h.neutral_vertices, axis=1)
    assert d.max() > 1.5, f"{control} moves the skin at most {d.max():.2f} mm"
    # the motion is local: most of the head does not move (the jaw carries the lower head)
    assert np.mean(d > 1e-9) < (0.6 if control == "jaw_drop" else 0.3), np.mean(d > 1e-9)
    # no triangle of the face folds over (each still faces away from the head's centre), and the
    # displacement varies smoothly: the change of displacement along an edge stays well under
    # the edge's length (a 1-ring strain)
    f = h.faces[h.face_vertex_mask[h.faces].all(axis=1)]
    P0, P1 = h.neutral_vertices, g.smooth
    n1 = np.cross(P1[f[:, 1]] - P1[f[:, 0]], P1[f[:, 2]] - P1[f[:, 0]])
    outward = np.einsum("ij,ij->i", n1, P1[f].mean(axis=1))
    assert outward.min() > 0.0, f"{control}: {np.sum(outward <= 0)} faces folded over"
    e0 = P0[f[:, 1]] - P0[f[:, 0]]
    de = (P1 - P0)[f[:, 1]] - (P1 - P0)[f[:, 0]]
    strain = np.linalg.norm(de, axis=1) / np.linalg.norm(e0, axis=1)
    assert np.quantile(strain, 0.99) < 1.2, np.quantile(strain, 0.99)


def test_controls_move_the_expected_features():
    h = tiny_head(0)
    P0 = h.neutral_vertices
    brow = _vertex_near(h, 15.0, 24.0)
    corner = _vertex_near(h, 31.0, -58.0)
    chin = _vertex_near(h, 0.0, -86.0)
    up = h.geometry({"inner_brow_raiser": 1.0}).smooth
    assert up[brow, 1] - P0[brow, 1] > 3.0                        # brows go up
    down = h.geometry({"brow_lowerer": 1.0}).smooth
    assert down[brow, 1] - P0[brow, 1] < -1.5                     # and down
    smile = h.geometry({"lip_corner_puller": 1.0}).smooth
    assert smile[corner, 1] - P0[corner, 1] > 2.5 and smile[corner, 0] - P0[corner, 0] > 2.5
    sad = h.geometry({"lip_corner_depressor": 1.0}).smooth
    assert sad[corner, 1] - P0[corner, 1] < -2.5
    jaw = h.geometry({"jaw_drop": 1.0}).smooth
    assert jaw[chin, 1] - P0[chin, 1] < -10.0                      # the chin goes down


def test_jaw_drop_opens_the_mouth_and_eye_closure_closes_the_eyes():
    h = tiny_head(0)
    up_lip, low_lip = _vertex_near(h, 0.0, anatomy.MOUTH.y_in + 2.2 + 3.2), _vertex_near(h, 0.0, anatomy.MOUTH.y_in + 2.2 - 3.2)
    rest = np.linalg.norm(h.neutral_vertices[up_lip] - h.neutral_vertices[low_lip])
    g = h.geometry({"jaw_drop": 1.0}).smooth
    opened = np.linalg.norm(g[up_lip] - g[low_lip])
    assert rest < 3.0 and opened > 15.0, (rest, opened)
    # eyes: the upper and lower lid margins above and below the iris
    s, eta, hu, hl = anatomy.EYE.local(np.array([40.0]), np.array([0.0]))
    line = 0.0 - eta[0]
    top, bottom = _vertex_near(h, 40.0, line + hu[0] + 0.6), _vertex_near(h, 40.0, line - hl[0] - 0.6)
    open_gap = np.linalg.norm(h.neutral_vertices[top] - h.neutral_vertices[bottom])
    c = h.geometry({"eye_closure": 1.0}).smooth
    closed_gap = np.linalg.norm(c[top] - c[bottom])
    assert open_gap > 7.0 and closed_gap < 0.45 * open_gap, (open_gap, closed_gap)


def test_same_vertices_and_faces_for_every_expression():
    h = tiny_head(1)
    faces = h.faces.copy()
    for ctr in ({}, {"jaw_drop": 1.0}, {"eye_closure": 0.7, "lip_pucker": 0.4}):
        g = h.geometry(ctr)
        assert g.detailed.shape == g.smooth.shape == h.neutral_vertices.shape
        assert np.array_equal(h.faces, faces)
        assert g.mesh().faces is h.faces and np.array_equal(g.mesh().uv, h.uv)


@pytest.mark.parametrize("bad, field", [({"smile": 1.0}, "controls.smile"),
                                        ({"jaw_drop": 1.5}, "controls.jaw_drop"),
                                        ({"jaw_drop": -0.1}, "controls.jaw_drop")])
def test_bad_controls_are_input_errors(bad, field):
    with pytest.raises(InputError, match=field.replace(".", r"\.")):
        tiny_head(0).geometry(bad)
