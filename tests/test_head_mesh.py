"""The UV-parameterised mesh: topology, welds, normals, resolutions and the layout cache."""

import numpy as np
from head_common import tiny_head

from facedetail.formats.mesh_io import vertex_normals
from synthetic_capture.head import layout
from synthetic_capture.head.mesh import UVMesh, refine, rows_mesh


def test_tiny_mesh_is_small_and_closed_except_the_neck_rim():
    h = tiny_head(0)
    assert len(h.uv) < 20000
    assert h.faces.dtype == np.int64 and h.uv.shape == (len(h.neutral_vertices), 2)
    assert h.uv.min() >= 0.0 and h.uv.max() <= 1.0
    # after welding the seam and the crown every edge has two faces, except along the rim
    w = h._mesh.weld
    f = w[h.faces]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]   # crown slivers
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, count = np.unique(e, axis=0, return_counts=True)
    edges, _ = np.unique(e, axis=0, return_counts=True)
    boundary = edges[count == 1]
    assert set(np.unique(count)) <= {1, 2}
    assert np.all(h.uv[boundary.ravel(), 1] == 0.0)                    # only the rim v = 0


def test_faces_face_outwards():
    # every triangle faces away from the head centre, except slivers inside the squeezed-shut
    # mouth slit (whose walls are the lips' inner faces)
    from synthetic_capture.head import anatomy, coords
    h = tiny_head(0)
    P = h.neutral_vertices
    slit = anatomy.MOUTH.inside_depth(coords.u_to_x(h.uv[:, 0]), coords.v_to_y(h.uv[:, 1])) > 0
    f = h.faces[~slit[h.faces].any(axis=1)]
    n = np.cross(P[f[:, 1]] - P[f[:, 0]], P[f[:, 2]] - P[f[:, 0]])
    big = np.linalg.norm(n, axis=1) > 1e-9
    out = np.einsum("ij,ij->i", n, P[f].mean(axis=1))
    assert np.all(out[big] > 0) and big.mean() > 0.99


def test_welded_normals_agree_with_facedetail_and_are_equal_across_the_seam():
    h = tiny_head(0)
    n = h._mesh.vertex_normals(h.neutral_vertices)
    ref = vertex_normals(h.neutral_vertices, h.faces)
    welded = (h._mesh.weld != np.arange(len(h.uv))) | np.isin(np.arange(len(h.uv)), h._mesh.weld[h._mesh.weld != np.arange(len(h.uv))])
    assert np.abs(n[~welded] - ref[~welded]).max() < 1e-12
    assert np.array_equal(n, n[h._mesh.weld])
    seam0 = np.flatnonzero(h.uv[:, 0] == 0.0)
    assert np.allclose(h.neutral_vertices[seam0], h.neutral_vertices[h._mesh.weld[seam0]])


def test_refine_splits_long_edges_and_keeps_the_mesh_conforming():
    # a unit square of two triangles; everything longer than 0.3 (in UV) is split
    uv, faces = rows_mesh([np.array([0.0, 1.0]), np.array([0.0, 1.0])], np.array([0.0, 1.0]))

    def too_long(uv, a, b):
        return np.linalg.norm(uv[a] - uv[b], axis=1) > 0.3

    def shorter(uv, p, q, r, s):
        return np.linalg.norm(uv[q] - uv[s], axis=1) < np.linalg.norm(uv[p] - uv[r], axis=1)

    uv2, f2 = refine(uv, faces, too_long, shorter)
    e = np.concatenate([f2[:, [0, 1]], f2[:, [1, 2]], f2[:, [2, 0]]])
    assert np.linalg.norm(uv2[e[:, 0]] - uv2[e[:, 1]], axis=1).max() <= 0.3
    t = uv2[f2]
    area = 0.5 * ((t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1]) - (t[:, 2, 0] - t[:, 0, 0]) * (t[:, 1, 1] - t[:, 0, 1]))
    assert area.min() > 0 and abs(area.sum() - 1.0) < 1e-12             # a conforming tiling
    m = UVMesh.build(uv2, f2)
    face, bary = m.texel_lookup(16)
    assert face.min() >= 0 and np.allclose(bary.sum(axis=2), 1.0)


def test_layout_cache_returns_what_is_computed():
    computed = layout._build_layout("tiny")
    mesh = layout.build_layout("tiny")
    assert np.array_equal(computed["uv"], mesh.uv)
    assert np.array_equal(computed["faces"], mesh.faces)
    assert np.array_equal(computed["weld"], mesh.weld)


def test_generic_layout_is_coarse():
    m = layout.build_layout("generic")
    assert 5000 <= m.n_vertices <= 10000


def test_layout_cache_key_covers_every_module_the_layout_uses():
    import re
    from pathlib import Path
    here = Path(layout.__file__).parent
    seen, todo = set(), ["layout"]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        src = (here / f"{m}.py").read_text()
        todo += re.findall(r"^\s*from \.(\w+) import", src, re.M)
        todo += [x.strip() for g in re.findall(r"^\s*from \. import ([\w, ]+)", src, re.M) for x in g.split(",")]
    assert seen <= set(layout.LAYOUT_SOURCES), seen - set(layout.LAYOUT_SOURCES)


def test_disk_cache_builds_once_and_prunes_older_code(tmp_path, monkeypatch):
    from synthetic_capture.head import cache
    monkeypatch.setenv("FACEDETAIL_CACHE", str(tmp_path))
    calls = []

    def build():
        calls.append(1)
        return {"a": np.arange(5), "b": np.eye(2)}
    stale = tmp_path / "head-demo-0123456789abcdef0123.npz"
    np.savez(stale, a=np.zeros(1))
    first = cache.load_or_build("demo", build, ("fields",))
    second = cache.load_or_build("demo", build, ("fields",))
    assert len(calls) == 1 and np.array_equal(first["b"], second["b"])
    assert not stale.exists() and len(list(tmp_path.glob("head-demo-*.npz"))) == 1
    monkeypatch.setenv("FACEDETAIL_CACHE", "off")
    cache.load_or_build("demo", build, ("fields",))
    assert len(calls) == 2
