"""UV-space truth: normal maps that agree with the mesh's normals, coverage, orientation."""

import numpy as np
from head_common import face_texels, tiny_head

from facedetail.formats.mesh_io import vertex_normals
from synthetic_capture.head import coords


def _point_in_triangles(uv_tri: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Brute force: for each point (N, 2), the triangle (of uv_tri (F, 3, 2)) containing it and
    its barycentric weights."""
    out_f, out_w = [], []
    a, b, c = uv_tri[:, 0], uv_tri[:, 1], uv_tri[:, 2]
    den = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    for q in p:
        wb = ((q[0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (q[1] - a[:, 1])) / den
        wc = ((b[:, 0] - a[:, 0]) * (q[1] - a[:, 1]) - (q[0] - a[:, 0]) * (b[:, 1] - a[:, 1])) / den
        wa = 1 - wb - wc
        k = np.flatnonzero((wa >= -1e-12) & (wb >= -1e-12) & (wc >= -1e-12))
        assert len(k) >= 1, q
        out_f.append(k[0])
        out_w.append((wa[k[0]], wb[k[0]], wc[k[0]]))
    return np.array(out_f), np.array(out_w)


def test_uv_normal_maps_agree_with_the_mesh_normals():
    h = tiny_head(0)
    g = h.geometry({"inner_brow_raiser": 1.0, "lip_corner_puller": 1.0, "jaw_drop": 0.5})
    T = h.texture_size
    rng = np.random.default_rng(0)
    face = face_texels(h)
    rows, cols = np.nonzero(face)
    pick = rng.choice(len(rows), 300, replace=False)
    r, c = rows[pick], cols[pick]
    p = np.stack([(c + 0.5) / T, (r + 0.5) / T], 1)
    f, w = _point_in_triangles(h.uv[h.faces], p)
    for mesh_P, uvmap in ((g.detailed, g.normals_detailed_uv), (g.smooth, g.normals_smooth_uv)):
        n = vertex_normals(mesh_P, h.faces)                    # facedetail's own implementation
        ref = np.einsum("ij,ijk->ik", w, n[h.faces[f]])
        ref /= np.linalg.norm(ref, axis=1, keepdims=True)
        got = uvmap[r, c]
        ang = np.degrees(np.arccos(np.clip(np.sum(ref * got, axis=1), -1, 1)))
        assert ang.max() < 0.05, ang.max()


def test_uv_maps_are_unit_float32_and_cover_the_layout():
    h = tiny_head(1)
    g = h.geometry({"nose_wrinkler": 1.0})
    T = h.texture_size
    for m in (g.normals_detailed_uv, g.normals_smooth_uv):
        assert m.shape == (T, T, 3) and m.dtype == np.float32
        assert np.abs(np.linalg.norm(m, axis=2) - 1).max() < 1e-5
    assert g.uv_mask.shape == (T, T) and g.uv_mask.dtype == bool and g.uv_mask.all()
    # the UV triangles tile the square once: positive areas that sum to 1
    t = h.uv[h.faces]
    area = 0.5 * ((t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1])
                  - (t[:, 2, 0] - t[:, 0, 0]) * (t[:, 1, 1] - t[:, 0, 1]))
    assert area.min() > 0 and abs(area.sum() - 1.0) < 1e-9


def test_uv_map_orientation_row_zero_is_v_zero():
    h = tiny_head(0)
    n = h.geometry({}).normals_smooth_uv
    T = h.texture_size
    assert n[-1, :, 1].mean() > 0.95                         # the last row (v = 1) is the crown
    # the face looks along +Z in the middle of the texture, +X is to the right of it (u up to
    # the right means the subject's left, world +X)
    mid = T // 2
    r = int(coords.y_to_v(40.0) * T)                            # the forehead
    assert n[r, mid, 2] > 0.9
    right = int(coords.x_to_u(90.0) * T)
    assert n[r, right, 0] > 0.5                                 # the left temple faces +X


def test_normals_only_change_where_the_expression_moved():
    from synthetic_capture.head import wrinkles
    h = tiny_head(0)
    T = h.texture_size
    g0 = h.geometry({})
    g = h.geometry({"brow_lowerer": 1.0})
    u, v = coords.texel_centres(T)
    X, Y = np.meshgrid(coords.u_to_x(u), coords.v_to_y(v))
    diff = np.any(g.normals_smooth_uv != g0.normals_smooth_uv, axis=2)
    assert diff.any() and Y[diff].min() > -20 and Y[diff].max() < 60      # the brow region only
    # the wrinkles change the detailed normals only near the glabella's region (within two
    # tiny-mesh edges, ~8 canonical units: vertex normals spread over two rings of faces)
    wr = np.any(g.normals_detailed_uv != g.normals_smooth_uv, axis=2)
    x0, x1, y0, y1 = next(f for f in wrinkles.FAMILIES if f.name == "glabella").box
    near = (X > x0 - 8) & (X < x1 + 8) & (Y > y0 - 8) & (Y < y1 + 8)
    assert wr.any() and not np.any(wr & ~near)
