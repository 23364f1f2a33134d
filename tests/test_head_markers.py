"""Markers: the thesis's landmarks, painted 3-4 mm discs that move with the skin, on the surface."""

import numpy as np
from head_common import tiny_head

from synthetic_capture.head import MARKER_IDS, REGION_CODES, coords
from synthetic_capture.head.markers import landmarks


def test_twenty_to_thirty_markers_at_the_thesis_landmarks():
    h = tiny_head(0)
    assert 20 <= len(MARKER_IDS) <= 30 and h.marker_ids == MARKER_IDS
    assert len(set(h.marker_vertices.tolist())) == len(MARKER_IDS)
    assert h.marker_vertices.dtype == np.int64
    assert 3.0 <= h.marker_diameter_mm <= 4.0
    c = h.marker_colour_linear
    assert c.shape == (3,) and c[2] > 3 * c[0] and c[2] > 3 * c[1]          # blue
    # "_l" is the subject's left, world +X
    P = h.neutral_vertices[h.marker_vertices]
    ids = list(MARKER_IDS)
    for base in ("brow_inner", "eye_outer", "cheek", "mouth_corner", "jaw"):
        assert P[ids.index(base + "_l"), 0] > 10 > -10 > P[ids.index(base + "_r"), 0]
    assert P[ids.index("forehead_c"), 1] > P[ids.index("nose_tip"), 1] > P[ids.index("chin"), 1]


def test_true_markers_are_surface_vertices_that_move_with_the_skin():
    h = tiny_head(0)
    ids = list(MARKER_IDS)
    g = h.geometry({"inner_brow_raiser": 1.0, "jaw_drop": 1.0})
    m = g.marker_positions
    assert np.array_equal(m, g.detailed[h.marker_vertices])
    d = m - h.neutral_vertices[h.marker_vertices]
    assert d[ids.index("brow_inner_l"), 1] > 3.0 and d[ids.index("chin"), 1] < -10.0
    assert np.linalg.norm(d[ids.index("forehead_c")]) < np.linalg.norm(d[ids.index("brow_inner_l")])


def test_painted_discs_are_centred_on_the_marker_vertices_and_3_to_4_mm_across():
    h = tiny_head(0)
    T = h.texture_size
    lab = h.labels == REGION_CODES["marker"]
    for k, (idx, cov) in enumerate(h._marker_discs()):
        vi = h.marker_vertices[k]
        u0, v0 = h.uv[vi]
        rows, cols = idx // T, idx % T
        # the disc's centroid is at the vertex (within a texel)
        cu = np.sum(cov * (cols + 0.5)) / cov.sum() / T
        cv = np.sum(cov * (rows + 0.5)) / cov.sum() / T
        assert abs(cu - u0) * T < 1.0 and abs(cv - v0) * T < 1.0, MARKER_IDS[k]
        # its area on the surface, from the neutral surface's local UV scale
        uv = np.array([[u0, v0], [u0 + 1e-4, v0], [u0, v0 + 1e-4]])
        P = h._neutral_at(uv)
        texel_area = np.linalg.norm(np.cross(P[1] - P[0], P[2] - P[0])) / (1e-4 * T) ** 2
        diameter = 2.0 * np.sqrt(cov.sum() * texel_area / np.pi)
        assert 3.0 <= diameter <= 4.0, (MARKER_IDS[k], diameter)
        assert lab.ravel()[idx[np.argmax(cov)]]
        # and the texture shows them: blue where a disc covers a texel fully
        full = idx[cov == 1.0]
        a = h.albedo().reshape(-1, 3)[full]
        assert np.allclose(a, h.marker_colour_linear, atol=1e-6), MARKER_IDS[k]


def test_generic_head_is_the_average_identity_on_a_coarse_mesh_with_the_same_uv_layout():
    h = tiny_head(0)
    mesh, mv = h.generic_head()
    assert 5000 <= len(mesh.vertices) <= 10000
    assert mesh.uv.min() >= 0 and mesh.uv.max() <= 1
    assert mv.shape == (len(MARKER_IDS),) and len(set(mv.tolist())) == len(mv)
    # the generic marker vertices are the landmarks' nearest vertices, and the subject's marker
    # vertices sit at (nearly) the same UV points
    lm = landmarks()
    gx, gy = coords.u_to_x(mesh.uv[mv, 0]), coords.v_to_y(mesh.uv[mv, 1])
    assert np.hypot(gx - lm[:, 0], gy - lm[:, 1]).max() < 5.0
    hx, hy = coords.u_to_x(h.uv[h.marker_vertices, 0]), coords.v_to_y(h.uv[h.marker_vertices, 1])
    assert np.hypot(hx - gx, hy - gy).max() < 2.0
    # not this subject: at the markers the generic head differs by millimetres
    assert np.linalg.norm(mesh.vertices[mv] - h.neutral_vertices[h.marker_vertices], axis=1).mean() > 2.0
    # the same object for every subject
    m2, mv2 = tiny_head(1).generic_head()
    assert np.array_equal(m2.vertices, mesh.vertices) and np.array_equal(mv2, mv)
