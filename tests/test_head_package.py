"""Head packages (synthetic_capture.head_package): import a user's head and render it.

Every package here is written by the project itself from the procedural head (tiny), so no
third-party asset is needed: exported then imported it gives the same truth and images; a
blendshape package gives neutral + sum of w (B - neutral); a "user-style" one (perturbed shape,
centimetres, another frame, layers placed by the landmarks) is aligned and mapped; each
malformed package fails with its own one-line message and writes nothing.
"""

import json
import re
import shutil

import head_common  # noqa: F401  (test cache location)
import numpy as np
import pytest
from head_common import tiny_head

from facedetail.cli import main
from facedetail.errors import InputError
from facedetail.formats.exr import read_exr, write_exr
from facedetail.formats.images import write_png
from facedetail.formats.mesh_io import read_ply
from synthetic_capture.head import PRESETS
from synthetic_capture.head_package import export_package, load_package
from synthetic_capture.head_package.mapping import uv_to_material
from synthetic_capture.head_package.subdivide import subdivide

TOL_MM = 1e-4          # exported positions are exact; the seam's welded copies differ by ~4e-6


@pytest.fixture(scope="module")
def packages(tmp_path_factory):
    root = tmp_path_factory.mktemp("packages")
    return {"meshes": export_package(root / "meshes", 0, "tiny").parent,
            "blend": export_package(root / "blend", 0, "tiny", blendshapes=True).parent,
            "user": export_package(root / "user", 0, "tiny", blendshapes=True,
                                   user_style=True).parent}


@pytest.fixture(scope="module")
def imported(packages):
    pkg = load_package(packages["meshes"])
    return pkg, pkg.make_head(0, "tiny")


def _all_expressions(preset):
    return {**preset.expressions, **preset.held_out}


def test_exported_then_imported_head_has_the_same_truth(imported):
    pkg, h = imported
    p = tiny_head(0)
    assert np.array_equal(h.faces, p.faces) and np.array_equal(h.uv, p.uv)
    assert np.array_equal(h.marker_vertices, p.marker_vertices)
    assert np.array_equal(h.face_vertex_mask, p.face_vertex_mask)
    assert h.texture_size == p.texture_size and h.uv_mask.all()
    assert h._sub.n_new == 0                      # tiny edges already meet the tiny rule
    ours = _all_expressions(pkg.PRESETS["tiny"])
    for name, controls in _all_expressions(PRESETS["tiny"]).items():
        gp, gi = p.geometry(controls), h.geometry(ours[name])
        assert gi.wrinkle_controls == {k: v for k, v in controls.items() if v}
        for a in ("smooth", "detailed", "normals_smooth", "normals_detailed"):
            assert np.abs(getattr(gp, a) - getattr(gi, a)).max() < TOL_MM, (name, a)
        assert np.array_equal(gp.height, gi.height)
        assert np.array_equal(gp.height_uv, gi.height_uv)
        for a in ("normals_detailed_uv", "normals_smooth_uv"):
            assert np.abs(getattr(gp, a) - getattr(gi, a)).max() < TOL_MM, (name, a)
    # the albedo: every layer identical but the marker discs, whose rims differ by the tiny
    # mesh's chord (the procedural head paints them on its analytic surface)
    for k, layer in p.albedo_layers.items():
        d = np.abs(layer - h.albedo_layers[k]).max()
        assert d == 0.0 if k != "marker" else d < 0.05, k
    assert (h.labels != p.labels).mean() < 1e-3
    from synthetic_capture.head import template_labels
    assert np.array_equal(pkg.template_labels(), template_labels())


def _marker_rims(truth_view_labels: np.ndarray) -> np.ndarray:
    import cv2

    from facedetail.formats.capture_format import REGION_CODES
    m = (np.rint(truth_view_labels) == REGION_CODES["marker"]).astype(np.uint8)
    return cv2.dilate(m, np.ones((13, 13), np.uint8)).astype(bool)    # 6 px around


def test_exported_then_imported_head_renders_the_same_images(tmp_path, packages):
    from synthetic_capture.capture import run_capture
    ov = {"render": {"spp": 2}}
    a, b = tmp_path / "procedural", tmp_path / "imported"
    run_capture(a, preset="tiny", overrides=ov)
    run_capture(b, preset="tiny", overrides=ov, heads=load_package(packages["meshes"]))
    for e in ("neutral", "smile"):
        for v in ("left", "center", "right"):
            x = read_exr(a / f"frames/{e}/{v}.exr")["RGB"]
            y = read_exr(b / f"frames/{e}/{v}.exr")["RGB"]
            rims = _marker_rims(read_exr(a / f"truth/{e}/{v}.exr")["labels"])
            assert np.abs(x - y)[~rims].max() < 1e-5, (e, v)      # identical off the markers
            assert np.abs(x - y).max() < 0.05
            tx, ty = read_exr(a / f"truth/{e}/{v}.exr"), read_exr(b / f"truth/{e}/{v}.exr")
            for k in ("normal", "position", "depth", "uv"):
                assert np.abs(tx[k] - ty[k]).max() < 1e-3, (e, v, k)
        ux, uy = read_exr(a / f"truth/{e}/uv_maps.exr"), read_exr(b / f"truth/{e}/uv_maps.exr")
        for k in ux:
            assert np.abs(ux[k] - uy[k]).max() < TOL_MM, k
    cap = json.loads((b / "capture.json").read_text())
    head = cap["extra"]["head"]
    assert head["source"] == "head package" and head["placement"].startswith("the harness UV")
    assert "template" in head["generic_head"]
    assert "head" not in json.loads((a / "capture.json").read_text())["extra"]
    truth = json.loads((b / "truth/truth.json").read_text())
    assert truth["generator"]["head"]["name"] == head["name"]
    # the generic head is not the subject's mesh, and its markers sit at the subject's UVs
    g = read_ply(b / "generic_head.ply")
    assert np.abs(g.vertices - tiny_head(0).neutral_vertices).max() > 1.0
    assert np.allclose(g.uv[cap["markers"]["vertex_indices"]],
                       tiny_head(0).uv[tiny_head(0).marker_vertices], atol=1e-6)


def test_blendshape_package_reproduces_the_weighted_sum(packages):
    pkg = load_package(packages["blend"])
    h = pkg.make_head(0, "tiny")
    p = tiny_head(0)
    shape = {c: p.geometry({c: 1.0}).smooth for c in pkg.spec.shapes}
    for name, weights in _all_expressions(pkg.PRESETS["tiny"]).items():
        by_hand = p.neutral_vertices + sum(w * (shape[c] - p.neutral_vertices)
                                           for c, w in weights.items())
        g = h.geometry(weights)
        assert np.abs(g.smooth - by_hand).max() < TOL_MM, name
        assert g.wrinkle_controls == {k: v for k, v in sorted(weights.items()) if v}
        # the wrinkles are the procedural model's for the same controls, on that mesh
        assert np.abs(g.detailed - (g.smooth + g.height[:, None] * g.normals_smooth)).max() < 1e-9
    two = h.geometry({"lip_corner_puller": 0.5, "brow_lowerer": 0.5}).smooth
    assert np.abs(two - (0.5 * shape["lip_corner_puller"] + 0.5 * shape["brow_lowerer"])).max() < TOL_MM


def test_user_style_package_is_aligned_and_placed_by_its_landmarks(packages):
    pkg = load_package(packages["user"])
    h = pkg.make_head(0, "tiny")
    p = tiny_head(0)
    lo = pkg.loaded
    # centimetres in another frame: back to mm, near the procedural head (a 2 mm change of
    # shape, and the alignment is onto the average head, not this one)
    assert pkg.spec.units == "cm" and lo.frame.scale == 10.0
    d = np.linalg.norm(lo.neutral[p.marker_vertices] - p.neutral_vertices[p.marker_vertices], axis=1)
    assert np.median(d) < 12.0
    # the landmark mapping against the exact canonical coordinates (the files keep the harness
    # layout, so the truth is known): a few mm over the face
    mx, my = pkg.material(lo.mesh.uv, lo.neutral)
    ex, ey = uv_to_material(lo.mesh.uv)
    face = p.face_vertex_mask
    err = np.hypot(mx - ex, my - ey)[face]
    assert np.median(err) < 3.0 and np.percentile(err, 90) < 8.0
    # markers transferred from the landmarks; the wrinkle model placed there
    assert np.array_equal(h.marker_vertices, p.marker_vertices)
    g = h.geometry({"lip_corner_puller": 1.0, "cheek_raiser": 0.8})
    assert g.height.min() < -0.3 and g.height_uv.min() < -0.3
    assert (h.labels != p.labels).mean() < 0.02
    desc = h.description()
    assert desc["placement"].startswith("landmarks") and desc["markers"]["given"] == []


def test_template_density_package_is_subdivided_and_its_generic_head_stays_coarse(tmp_path):
    """--as-scan: the subject sampled on the method's coarse generic layout (a scan-fitted
    template's density); the import subdivides the face to the preset's edge rule, the generic
    head keeps the template's vertices (not the rendered mesh's), the markers land near the
    procedural head's."""
    from synthetic_capture.head.layout import RESOLUTIONS, build_layout
    toml = export_package(tmp_path / "scan", 0, "tiny", blendshapes=True, user_style=True,
                          density="template")
    pkg = load_package(toml.parent)
    layout = build_layout("generic")
    n_template = len(layout.uv)            # one vertex per UV corner, as the import reads OBJ
    assert len(pkg.loaded.neutral) == n_template
    generic, _ = pkg.generic
    assert len(generic.vertices) == n_template
    h = pkg.make_head(0, "tiny")
    assert h._sub.n_new > 0 and len(h.uv) > len(layout.uv)
    P = h.neutral_vertices
    e = np.concatenate([np.linalg.norm(P[h.faces[:, i]] - P[h.faces[:, (i + 1) % 3]], axis=1)
                        for i in range(3)])
    face_faces = np.tile(h.face_vertex_mask[h.faces].all(axis=1), 3)
    assert e[face_faces].max() <= RESOLUTIONS["tiny"].edge_face * 1.05
    p = tiny_head(0)
    markers = P[h.marker_vertices]
    d = np.linalg.norm(markers - p.neutral_vertices[p.marker_vertices], axis=1)
    assert np.median(d) < 12.0        # a 2 mm change of shape, aligned onto the average head
    with pytest.raises(InputError, match="density"):
        export_package(tmp_path / "bad", 0, "tiny", density="dense")


def test_generic_head_is_the_mean_of_the_identities(tmp_path, packages):
    pkg_dir = tmp_path / "ids"
    shutil.copytree(packages["meshes"], pkg_dir)
    with open(pkg_dir / "head.toml", "a") as f:
        f.write('\n[identities]\na = "expressions/smile.obj"\nb = "expressions/anger.obj"\n')
    pkg = load_package(pkg_dir)
    mesh, how = pkg.generic
    lo = pkg.loaded
    assert np.allclose(mesh.vertices, 0.5 * (lo.identities["a"] + lo.identities["b"]))
    assert how.startswith("mean of the package's 2 identities")


def test_subdivision_meets_the_edge_rule_keeps_uvs_and_welds_seams():
    from synthetic_capture.head.mesh import UVMesh
    from synthetic_capture.rig.analytic import uv_sphere
    sphere = uv_sphere(90.0, 24, 12)
    # weld the seam (u = 0 and u = 1) and the poles, as an OBJ's shared positions would
    key = np.round(sphere.vertices, 9)
    _, first = np.unique(key, axis=0, return_index=True)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    weld = first[inv.ravel()]
    coarse = UVMesh(sphere.uv, sphere.faces, weld)
    verts = sphere.vertices[weld]
    stretched = verts * np.array([1.2, 1.0, 1.0])
    sub = subdivide(coarse, [verts, stretched],
                    lambda uv, P, lo: np.full(len(uv) - lo, 9.0))
    P = sub.apply(verts)
    f = sub.faces
    for Q in (P, sub.apply(stretched)):
        e = np.linalg.norm(Q[f] - Q[np.roll(f, 1, axis=1)], axis=2)
        assert e.max() <= 9.0 + 1e-9
    assert np.array_equal(P[:len(verts)], verts)                           # old vertices kept
    assert np.abs(np.linalg.norm(P, axis=1) - 90.0).max() < 0.2    # curved (flat midpoints: 0.8 mm in)
    for ab, start in zip(sub.rounds, np.cumsum([len(sphere.uv)] + [len(r) for r in sub.rounds])):
        new = np.arange(start, start + len(ab))
        assert np.allclose(sub.uv[new], 0.5 * (sub.uv[ab[:, 0]] + sub.uv[ab[:, 1]]))
    assert np.array_equal(P, P[sub.weld])                                  # seam twins: one point
    # conforming: every edge is shared by at most two faces
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert counts.max() <= 2


# --- malformed packages ------------------------------------------------------------------------


def _edit(path, old, new, count=1):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, count))


def _obj_lines(path, prefix):
    return [i for i, ln in enumerate(path.read_text().splitlines()) if ln.startswith(prefix)]


def _set_line(path, index, line):
    lines = path.read_text().splitlines()
    lines[index] = line
    path.write_text("\n".join(lines) + "\n")


def _no_uvs(d):
    lines = [ln for ln in (d / "neutral.obj").read_text().splitlines() if not ln.startswith("vt")]
    lines = [re.sub(r"(\d+)/\d+", r"\1", ln) if ln.startswith("f ") else ln for ln in lines]
    (d / "neutral.obj").write_text("\n".join(lines) + "\n")


def _drop_last_face(d):
    p = d / "expressions/smile.obj"
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines[:-1]) + "\n")


def _marker_out_of_range(d):
    head, _, markers = (d / "head.toml").read_text().partition("[markers]")
    (d / "head.toml").write_text(head + "[markers]" + markers.replace("\nchin = ",
                                                                      "\nchin = 9999999\n# ", 1))


def _wrong_texture(d):
    write_png(d / "albedo.png", np.zeros((64, 32, 3), np.uint8))
    _edit(d / "head.toml", "texture_size = 256", 'texture_size = 256\nalbedo = "albedo.png"')


def _wrong_displacement(d):
    write_exr(d / "smile_h.exr", {"Y": np.zeros((128, 128), np.float32)})
    with open(d / "head.toml", "a") as f:
        f.write('\n[displacement]\nsmile = "smile_h.exr"\n')


MALFORMED = {
    "missing file": ("meshes", lambda d: _edit(d / "head.toml", '"neutral.obj"', '"nope.obj"'),
                     ("head.toml", "neutral", "file not found", "nope.obj")),
    "topology mismatch": ("meshes", _drop_last_face,
                          ("smile.obj", "expressions.smile", "topology mismatch")),
    "no UVs": ("meshes", _no_uvs, ("neutral.obj", "vt", "no UVs")),
    "UVs out of range": ("meshes", lambda d: _set_line(d / "neutral.obj",
                                                       _obj_lines(d / "neutral.obj", "vt ")[50],
                                                       "vt 1.5 0.5"),
                         ("neutral.obj", "vt", "outside [0, 1]")),
    "NaN vertex": ("meshes", lambda d: _set_line(d / "neutral.obj",
                                                 _obj_lines(d / "neutral.obj", "v ")[7],
                                                 "v nan 0 0"),
                   ("neutral.obj", "v", "vertex 7 is not finite")),
    "wrong units": ("meshes", lambda d: _edit(d / "head.toml", 'units = "mm"', 'units = "m"'),
                    ("head.toml", "units", "spans", "are the units right")),
    "unknown blendshape": ("blend", lambda d: _edit(d / "head.toml", "smile = { ",
                                                    "smile = { mouthSmile = 1.0, "),
                           ("head.toml", "expressions.smile.mouthSmile", "unknown blendshape")),
    "weights not numbers": ("blend", lambda d: _edit(d / "head.toml",
                                                     "smile = { lip_corner_puller = 1.0",
                                                     'smile = { lip_corner_puller = "a lot"'),
                            ("head.toml", "expressions.smile.lip_corner_puller",
                             "expected a number")),
    "landmarks missing": ("meshes", lambda d: _edit(d / "head.toml",
                                                    "\nnose_tip = ", "\n# nose_tip = "),
                          ("head.toml", "landmarks", "missing nose_tip")),
    "marker vertex out of range": ("meshes", lambda d: _marker_out_of_range(d),
                                   ("head.toml", "markers.chin", "vertex 9999999 out of range")),
    "texture of the wrong shape": ("meshes", _wrong_texture,
                                   ("head.toml", "albedo", "square RGB", "(64, 32, 3)")),
    "displacement map of the wrong size": ("meshes", _wrong_displacement,
                                           ("head.toml", "displacement.smile", "128 x 128",
                                            "expected 256 x 256")),
    "degenerate face": ("meshes", lambda d: _set_line(d / "neutral.obj",
                                                      _obj_lines(d / "neutral.obj", "f ")[3],
                                                      "f 5/5 5/5 6/6"),
                        ("neutral.obj", "f", "degenerate", "repeated corner")),
    "unknown key": ("meshes", lambda d: _edit(d / "head.toml", "format = 1",
                                              "format = 1\nunit = \"mm\""),
                    ("head.toml", "unit", "unknown key")),
}


@pytest.mark.parametrize("kind", list(MALFORMED))
def test_malformed_package_fails_with_its_own_message(tmp_path, packages, capsys, kind):
    base, edit, words = MALFORMED[kind]
    d = tmp_path / "pkg"
    shutil.copytree(packages[base], d)
    edit(d)
    out = tmp_path / "dataset"
    rc = main(["capture", "--preset", "tiny", "--head", str(d), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (kind, w, err)
    assert not out.exists()                                      # nothing written
    MESSAGES[kind] = err.split("error: ", 1)[1]


MESSAGES: dict = {}


def test_malformed_messages_are_distinct():
    if len(MESSAGES) < len(MALFORMED):
        pytest.skip("run with the malformed-package tests")
    assert len(set(MESSAGES.values())) == len(MESSAGES)


# --- command line ------------------------------------------------------------------------------


def test_head_from_package_exports_what_the_rig_renders(tmp_path, packages, imported, capsys):
    pkg, h = imported
    out = tmp_path / "x.ply"
    assert main(["head", "--from", str(packages["meshes"]), "--preset", "tiny", "--expression",
                 "smile", "--out", str(out)]) == 0
    g = h.geometry(pkg.PRESETS["tiny"].expressions["smile"])
    mesh = read_ply(out)
    assert np.allclose(mesh.vertices, g.detailed, atol=1e-3)
    assert (tmp_path / "x_albedo.png").is_file()
    rc = main(["head", "--from", str(packages["meshes"]), "--preset", "tiny", "--expression",
               "grin", "--out", str(tmp_path / "y.ply")])
    assert rc == 2 and "--expression" in capsys.readouterr().err


def test_export_package_command(tmp_path, capsys):
    d = tmp_path / "pkg"
    assert main(["head", "--seed", "1", "--preset", "tiny", "--export-package", str(d),
                 "--blendshapes"]) == 0
    pkg = load_package(d)
    assert set(pkg.PRESETS["tiny"].expressions) == set(PRESETS["tiny"].expressions)
    used = {c for w in PRESETS["tiny"].expressions.values() for c in w}
    assert pkg.spec.identity_seed == 1 and used <= set(pkg.spec.shapes)
    rc = main(["head", "--preset", "tiny", "--export-package", str(d)])      # not empty
    assert rc == 2 and "not an empty folder" in capsys.readouterr().err


def test_run_end_to_end_on_an_exported_package(tmp_path, packages, capsys):
    out = tmp_path / "run"
    rc = main(["run", "--preset", "tiny", "--head", str(packages["blend"]), "--out", str(out),
               "--method", "thesis", "--no-attribution", "--relight-expressions", "1",
               "--workers", "1"])
    assert rc == 0, capsys.readouterr().err
    report = json.loads((out / "report/report.json").read_text())
    text = json.dumps(report)
    assert "ndm_uv" in text and str(packages["blend"]) in text
    cap = json.loads((out / "dataset/capture.json").read_text())
    assert cap["extra"]["head"]["expressions"]["smile"] == "blendshapes"
