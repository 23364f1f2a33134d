"""`facedetail synthesize`: an edit and a motion-capture sequence through the command line."""

import json

import numpy as np
import pytest

from facedetail.cli import main
from facedetail.formats.exr import read_exr
from facedetail.formats.mesh_io import read_ply
from facedetail.formats.recon_format import Reconstruction


def _ids(recon):
    return Reconstruction(recon).marker_ids


def test_edit_writes_every_output(sphere_dataset, sphere_recon, tmp_path):
    r = Reconstruction(sphere_recon)
    pos, found = r.markers("brows_up")
    i = int(np.flatnonzero(found)[0])
    edit = {r.marker_ids[i]: pos[i].tolist()}
    (tmp_path / "edit.json").write_text(json.dumps(edit))
    rc = main(["synthesize", str(sphere_dataset), str(sphere_recon), "--markers",
               str(tmp_path / "edit.json"), "--out", str(tmp_path / "syn")])
    assert rc == 0
    out = tmp_path / "syn"
    for f in ("synthesis.json", "texture_uv.exr", "texture_uv.png", "ndm_uv.exr",
              "ndm_image.exr", "head.ply", "normalmap_tangent.png"):
        assert (out / f).is_file(), f
    doc = json.loads((out / "synthesis.json").read_text())
    for region, w in doc["weights"].items():
        assert abs(sum(w.values()) - 1) < 1e-6 and min(w.values()) >= 0, region
    assert doc["degradations"] == []  # every blend-weight QP converged
    head = read_ply(out / "head.ply")
    assert head.vertices.shape[1] == 3 and head.uv is not None
    assert np.isfinite(read_exr(out / "ndm_uv.exr")["ndm"]).all()


def test_sequence_reports_jitter_with_and_without_coherence(sphere_dataset, sphere_recon, tmp_path):
    r = Reconstruction(sphere_recon)
    a, _ = r.markers("neutral")
    b, _ = r.markers("jaw_open")
    rng = np.random.default_rng(0)
    frames = []
    for t in np.linspace(0, 1, 12):
        p = (1 - t) * a + t * b + rng.normal(0, 0.3, a.shape)
        frames.append({m: p[k].tolist() for k, m in enumerate(r.marker_ids)})
    (tmp_path / "seq.json").write_text(json.dumps(frames))
    rc = main(["synthesize", str(sphere_dataset), str(sphere_recon), "--sequence",
               str(tmp_path / "seq.json"), "--temporal", "50", "--out", str(tmp_path / "seq")])
    assert rc == 0
    doc = json.loads((tmp_path / "seq" / "sequence.json").read_text())
    assert doc["frames"] == 12 and (tmp_path / "seq" / "frame_0011" / "head.ply").is_file()
    j = doc["weight_jitter"]
    assert j["with_temporal"] < j["frame_by_frame"], j
    assert doc["degradations"] == []


def test_non_converged_qp_is_a_warning_and_a_record_or_with_strict_an_error(
        sphere_dataset, sphere_recon, tmp_path, capsys, monkeypatch):
    from facedetail.synthesis import synthesizer as syn

    real = syn.blend_weights
    monkeypatch.setattr(syn, "blend_weights", lambda *a, **k: real(*a, **{**k, "max_iter": 1}))
    r = Reconstruction(sphere_recon)
    pos, found = r.markers("brows_up")
    neutral, _ = r.markers(r.doc["neutral"])
    edit = {m: (0.5 * (pos[k] + neutral[k])).tolist() for k, m in enumerate(r.marker_ids) if found[k]}
    (tmp_path / "edit.json").write_text(json.dumps(edit))
    args = ["synthesize", str(sphere_dataset), str(sphere_recon), "--markers", str(tmp_path / "edit.json")]
    rc = main(args + ["--solver", "active_set", "--out", str(tmp_path / "syn")])
    err = capsys.readouterr().err
    assert rc == 0
    doc = json.loads((tmp_path / "syn" / "synthesis.json").read_text())
    assert doc["degradations"], doc["degradations"]
    for d in doc["degradations"]:
        assert d["stage"] == "blend_weights" and d["solver"] == "active_set"
        assert f"warning: region {d['region']}: " in err, err
    rc = main(args + ["--strict", "--out", str(tmp_path / "strict")])
    err = capsys.readouterr().err
    assert rc == 5 and "error: region" in err and "did not converge" in err, err
    assert not (tmp_path / "strict").exists()


@pytest.mark.parametrize("content,words", [
    ('{"nose": [0, 0, 0]}', "unknown marker id"),
    ('{"%s": [0, 0]}', "expected [x, y, z]"),
    ("not json", "not valid JSON"),
])
def test_bad_edit_is_named(sphere_dataset, sphere_recon, tmp_path, capsys, content, words):
    if "%s" in content:
        content = content % _ids(sphere_recon)[0]
    (tmp_path / "edit.json").write_text(content)
    rc = main(["synthesize", str(sphere_dataset), str(sphere_recon), "--markers",
               str(tmp_path / "edit.json"), "--out", str(tmp_path / "syn")])
    err = capsys.readouterr().err
    assert rc == 2 and words in err and "edit.json" in err, err
    assert not (tmp_path / "syn").exists()


@pytest.mark.parametrize("composition", ["thesis", "departure"])
def test_an_edit_at_a_prototype_writes_that_prototypes_detail_map_of_the_composition(
        sphere_dataset, sphere_recon, tmp_path, composition):
    """--composition: the written ndm_uv.exr is the prototype's map of that composition (its NDM,
    or its recovered normals less its head's), and synthesis.json names the composition."""
    from facedetail.formats.capture_format import read_capture
    from facedetail.synthesis.composition import HeadNormalsUV, detail_maps
    from facedetail.synthesis.synthesizer import PrototypeSet

    r, capture = Reconstruction(sphere_recon), read_capture(sphere_dataset)
    generic = read_ply(capture.root / capture.generic_head)
    protos = PrototypeSet.from_reconstruction(r, generic, capture.markers.vertex_indices)
    k = protos.names.index("brows_up")
    (tmp_path / "edit.json").write_text(json.dumps(dict(zip(r.marker_ids,
                                                            protos.markers[k].tolist()))))
    rc = main(["synthesize", str(sphere_dataset), str(sphere_recon), "--markers",
               str(tmp_path / "edit.json"), "--composition", composition,
               "--out", str(tmp_path / "syn")])
    assert rc == 0
    assert json.loads((tmp_path / "syn" / "synthesis.json").read_text())["composition"] == \
        composition
    got = read_exr(tmp_path / "syn" / "ndm_uv.exr")
    uv = r.layers("brows_up", "uv")
    want = detail_maps(composition, uv, r.coarse_mesh("brows_up").vertices,
                       r.coarse_mesh(r.doc["neutral"]).vertices,
                       HeadNormalsUV(generic, uv["ndm"].shape[0]))
    ok = got["valid"] > 0.5
    assert ok.sum() > 0.5 * uv["ndm_valid"].sum()
    np.testing.assert_allclose(got["ndm"][ok], want[ok], atol=1e-4)
    if composition == "departure":      # not the NDM: the sphere's heads differ from the neutral's
        assert np.abs(want - np.where(uv["ndm_valid"][..., None], uv["ndm"], 0))[ok].max() > 0.01
