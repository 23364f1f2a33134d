"""`facedetail capture --preset tiny` end to end: the dataset format, determinism, resume after
kill -9, the lock, and the refusals.

Runs on the procedural head package when it is installed, and on the analytic sphere head
(synthetic_capture.rig.analytic, same API) until then.
"""

import importlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

from facedetail.errors import InputError, LockedError
from facedetail.formats.atomic import folder_lock
from facedetail.formats.capture_format import VIEWS, read_capture
from facedetail.formats.exr import COMPRESSION, read_exr
from facedetail.formats.images import write_png
from facedetail.formats.mesh_io import read_vertices_ply, write_vertices_ply
from synthetic_capture.capture import run_capture
from synthetic_capture.rig import analytic
from synthetic_capture.truth_format import VIEW_LAYERS, read_truth

try:
    HEADS = importlib.import_module("synthetic_capture.head")
    if not all(hasattr(HEADS, a) for a in ("make_head", "PRESETS")):
        HEADS = analytic  # the package is still being written
except ImportError:
    HEADS = analytic

SEED = 7
# The CLI in a subprocess; with the analytic stand-in injected as the head package if needed.
_CLI = ("import sys\n"
        "if {inject}:\n"
        "    from synthetic_capture.rig import analytic\n"
        "    sys.modules['synthetic_capture.head'] = analytic\n"
        "from facedetail.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n").format(inject=HEADS is analytic)


def _cli(*args, **kw):
    env = dict(os.environ, FACEDETAIL_QUIET="1")
    return subprocess.Popen([sys.executable, "-c", _CLI, "capture", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".lock"}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "ds"
    stats = run_capture(out, preset="tiny", seed=SEED, heads=HEADS)
    return out, stats


def test_dataset_is_complete_readable_and_consistent(reference):
    out, stats = reference
    assert stats.views_rendered == stats.views_total
    cap = read_capture(out)  # the method's reader: checks every file and size
    preset = HEADS.PRESETS["tiny"]
    assert cap.expressions == list(preset.expressions) and cap.neutral == preset.neutral
    assert cap.held_out == list(preset.held_out) == cap.extra["held_out"]["expressions"]
    assert cap.load_image(cap.held_out[0], "left").shape == (256, 256, 3)
    truth = read_truth(out)
    assert truth.verify() == []
    assert truth.expressions == list(preset.expressions) + list(preset.held_out)
    assert stats.views_total == 3 * len(truth.expressions)
    for e in truth.expressions:
        for v in VIEWS:
            assert (out / f"frames/{e}/{v}.png").is_file()
            assert set(read_exr(out / f"truth/{e}/{v}.exr")) == set(VIEW_LAYERS)
    assert not (out / ".capture").exists()
    # the exported cameras reproject the truth's positions onto their pixel centres
    for v in VIEWS:
        t = truth.view(cap.neutral, v)
        rows, cols = np.nonzero(t.mask)
        px = cap.cameras[v].project(t.position[rows, cols].astype(np.float64))
        assert np.abs(px - np.stack([cols, rows], 1)).max() < 1e-3
    # the PNG is the EXR through noise, the sRGB curve and 8 bits
    for v in VIEWS:
        png, exr = cap.load_image(cap.neutral, v, "png"), cap.load_image(cap.neutral, v, "exr")
        lit = truth.view(cap.neutral, v).mask & (exr.min(-1) > 0.05) & (exr.max(-1) < 0.9)
        rel = np.median(np.abs(png[lit] / exr[lit] - 1))
        assert rel < 0.03, f"{v}: PNG vs EXR median {rel:.3%}"
    # markers: 3D truth per expression; their ids and the generic head's indices in capture.json
    m = truth.markers_mm(cap.neutral)
    assert m.shape == (len(cap.markers.ids), 3)
    assert truth.marker_ids == list(cap.markers.ids)
    moved = [np.abs(truth.markers_mm(e) - m).max() for e in truth.expressions[1:]]
    assert max(moved) > 0.5  # expressions move markers
    # the true NDM the reader derives equals the head's own normal maps' difference, made anew
    doc = json.loads((out / "truth/truth.json").read_text())
    head = HEADS.make_head(doc["generator"]["head_seed"], doc["generator"]["head_resolution"])
    e = cap.expressions[1]
    want = (np.asarray(head.geometry(truth.controls(e)).normals_detailed_uv, np.float32)
            - np.asarray(head.geometry(truth.controls(cap.neutral)).normals_detailed_uv,
                         np.float32))
    uv = truth.uv_maps(e)
    assert np.abs(uv.ndm_true - want * uv.mask[..., None]).max() < 1e-6
    assert np.abs(uv.ndm_true).max() > 0.01
    assert np.abs(truth.uv_maps(cap.neutral).ndm_true).max() == 0
    assert doc["seed"] == SEED and doc["versions"]["mitsuba"]
    # the camera frames in the codec every EXR reader opens, the truth in the faster one
    for path, codec in ((out / "frames" / cap.neutral / "center.exr", "zip"),
                        (out / "truth" / cap.neutral / "center.exr", "zstd"),
                        (out / "truth" / e / "uv_maps.exr", "zstd")):
        with OpenEXR.File(str(path), header_only=True) as f:
            assert f.header()["compression"] == COMPRESSION[codec], path


def test_truth_meshes_share_one_topology_and_come_back_to_a_micrometre(reference, tmp_path):
    from facedetail.formats.mesh_io import read_ply, write_ply
    from synthetic_capture.truth_format import TOPOLOGY_FILE, mesh_file

    out, _ = reference
    truth = read_truth(out)
    doc = json.loads((out / "truth/truth.json").read_text())
    head = HEADS.make_head(doc["generator"]["head_seed"], doc["generator"]["head_resolution"])
    topo = read_ply(out / TOPOLOGY_FILE)
    np.testing.assert_array_equal(topo.faces, head.faces)
    for e in (truth.neutral, truth.expressions[1]):
        g = head.geometry(truth.controls(e))
        for kind, want in (("detailed", g.detailed), ("smooth", g.smooth)):
            m = truth.mesh(e, kind)
            assert np.abs(m.vertices - want).max() < 1e-3    # mm: 1 µm
            np.testing.assert_array_equal(m.faces, head.faces)
            np.testing.assert_allclose(m.uv, head.uv, atol=1e-7)
            # the expression's own file holds vertices only: the faces are stored once
            assert read_vertices_ply(out / mesh_file(e, kind)).faces.shape == (0, 3)
    # a dataset from before topology.ply (whole meshes per expression) reads the same
    old = tmp_path / "old"
    (old / "truth" / truth.neutral).mkdir(parents=True)
    (old / "truth" / "truth.json").write_text((out / "truth/truth.json").read_text())
    write_ply(old / mesh_file(truth.neutral, "detailed"), truth.mesh(truth.neutral))
    again = read_truth(old).mesh(truth.neutral)
    np.testing.assert_array_equal(again.vertices, truth.mesh(truth.neutral).vertices)
    np.testing.assert_array_equal(again.faces, head.faces)
    # an expression file of another vertex count is refused, naming it
    (old / "truth" / "topology.ply").write_bytes((out / TOPOLOGY_FILE).read_bytes())
    (old / "truth" / "e2").mkdir()
    write_vertices_ply(old / mesh_file("e2", "smooth"), topo.vertices[:-1])
    odd = read_truth(old)
    odd.doc["expressions"]["e2"] = odd.doc["expressions"][truth.neutral]
    with pytest.raises(InputError, match="smooth.ply.*expected"):
        odd.mesh("e2", "smooth")


@pytest.mark.skipif(HEADS is analytic, reason="the analytic stand-in has no template labels")
def test_template_labels_of_the_generic_head_reach_the_method(reference):
    """The capture ships the generic head's brows/lips/eyes (the thesis's annotated template) and
    the reconstructor's skip mask uses them: they cover the subject's own brow/lip/eye pixels."""
    from facedetail.acquisition.reconstruct import _template_labels
    from facedetail.formats.capture_format import REGION_CODES
    out, _ = reference
    cap = read_capture(out)
    labels = _template_labels(cap)
    assert labels is not None and labels.dtype == np.uint8
    assert set(np.unique(labels)) <= {REGION_CODES[r] for r in ("skin", "brow", "lip", "eye")}
    truth = read_truth(out).view(cap.neutral, "center")
    T = labels.shape[0]
    j = np.clip((truth.uv[..., 0] * T).astype(int), 0, T - 1)
    i = np.clip((truth.uv[..., 1] * T).astype(int), 0, T - 1)
    for region in ("brow", "lip"):
        own = truth.mask & (truth.labels == REGION_CODES[region])
        hit = (labels[i, j] == REGION_CODES[region])[own].mean()
        assert own.sum() > 20 and hit > 0.8, f"{region}: template covers {hit:.0%} of the subject's"


def test_same_seed_same_bytes_other_seed_other_noise(reference, tmp_path):
    out, _ = reference
    again = tmp_path / "again"
    run_capture(again, preset="tiny", seed=SEED, heads=HEADS)
    a, b = _files(out), _files(again)
    assert a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []
    other = tmp_path / "other"
    run_capture(other, preset="tiny", seed=SEED + 1, heads=HEADS)
    assert _files(other)["frames/neutral/center.png"] != a["frames/neutral/center.png"]


def test_kill_9_then_resume_is_byte_identical_and_the_lock_refuses_others(reference, tmp_path):
    out = tmp_path / "killed"
    proc = _cli("--preset", "tiny", "--seed", str(SEED), "--out", str(out))
    done = out / ".capture" / "done"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if done.is_dir() and any(p.name in VIEWS for p in done.rglob("*")):
            break
        time.sleep(0.01)
    assert proc.poll() is None, f"the capture ended before it could be killed: {proc.stderr.read()}"
    with pytest.raises(LockedError):  # a second writer is refused while the first holds DIR
        run_capture(out, preset="tiny", seed=SEED, resume=True, heads=HEADS)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "COMPLETE").exists()
    n_done = sum(1 for p in done.rglob("*") if p.name in VIEWS)
    res = _cli("--preset", "tiny", "--seed", str(SEED), "--out", str(out), "--resume")
    stdout, stderr = res.communicate(timeout=300)
    assert res.returncode == 0, stderr
    assert f"{3 * len(read_truth(out).expressions) - n_done} of" in stdout
    ref, got = _files(reference[0]), _files(out)
    assert ref.keys() == got.keys()
    assert [k for k in ref if ref[k] != got[k]] == []


def test_refusals_change_nothing(reference, tmp_path):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not empty"):
        run_capture(out, preset="tiny", seed=SEED, heads=HEADS)
    with pytest.raises(InputError, match="no interrupted capture"):
        run_capture(out, preset="tiny", seed=SEED, resume=True, heads=HEADS)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    # a held lock refuses a writer even on an empty folder
    locked = tmp_path / "locked"
    with folder_lock(locked):
        with pytest.raises(LockedError):
            run_capture(locked, preset="tiny", seed=SEED, heads=HEADS)
    # resuming with another seed than the interrupted run is refused
    part = tmp_path / "partial"
    run_capture(part, preset="tiny", seed=SEED, heads=HEADS)
    (part / "COMPLETE").unlink()
    (part / ".capture").mkdir()
    (part / ".capture" / "run.json").write_text(json.dumps({"seed": SEED + 5}))
    with pytest.raises(InputError, match="different config, seed or head"):
        run_capture(part, preset="tiny", seed=SEED, resume=True, heads=HEADS)


def test_cli_errors_exit_non_zero_with_the_field(tmp_path):
    toml = tmp_path / "rig.toml"
    toml.write_text('[reflectance]\nmodel = "velvet"\n')
    out = tmp_path / "ds"
    proc = _cli("--preset", "tiny", "--config", str(toml), "--out", str(out))
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert f"{toml}: reflectance.model: expected one of lambert, specular, soft" in stderr
    assert not out.exists()


def test_soft_skin_specular_skin_and_a_pattern_through_the_whole_capture(tmp_path):
    pattern = np.full((16, 16, 3), 255, np.uint8)
    pattern[:, 8:] = 60
    write_png(tmp_path / "pattern.png", pattern)
    toml = tmp_path / "rig.toml"
    toml.write_text('[light]\npattern = "pattern.png"\n[reflectance]\nmodel = "soft"\n')
    out = tmp_path / "soft"
    run_capture(out, preset="tiny", config=toml, seed=SEED, heads=HEADS)
    cap = read_capture(out)
    assert cap.extra["light_pattern"] == "light_pattern.exr"
    assert np.allclose(read_exr(out / "light_pattern.exr")["RGB"][0, 0], 1.0)
    assert read_truth(out).verify() == []
    spec = tmp_path / "spec"
    run_capture(spec, preset="tiny", seed=SEED, heads=HEADS,
                overrides={"reflectance": {"model": "specular"}, "ambient": 0.0})
    a = read_capture(spec).load_image("neutral", "center", "exr")
    b = read_capture(out).load_image("neutral", "center", "exr")
    assert np.abs(a - b).max() > 0.01  # the models render differently


def test_truth_reader_checks_hashes_and_fields(reference, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(reference[0], copy)
    png = copy / "frames/neutral/left.png"
    png.write_bytes(png.read_bytes()[:-1] + b"\0")
    truth = read_truth(copy)
    assert truth.verify() == ["frames/neutral/left.png"]
    with pytest.raises(InputError, match="no expression 'smirk'"):
        truth.view("smirk", "left")
    doc = json.loads((copy / "truth/truth.json").read_text())
    doc["schema_version"] = 99
    (copy / "truth/truth.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="schema_version"):
        read_truth(copy)
    with pytest.raises(InputError, match="file not found"):
        read_truth(tmp_path / "nowhere")


def test_head_seed_fixes_the_head_while_the_seed_changes_the_noise():
    import synthetic_capture.rig.analytic as analytic
    from synthetic_capture.capture import plan_capture

    a, _ = plan_capture("tiny", seed=3, overrides={"head": {"seed": 7}}, heads=analytic)
    b, _ = plan_capture("tiny", seed=4, overrides={"head": {"seed": 7}}, heads=analytic)
    c, _ = plan_capture("tiny", seed=4, heads=analytic)
    assert a.head_seed == b.head_seed != c.head_seed and a.seed != b.seed
