"""`facedetail reconstruct` on a rendered analytic head: markers, recon folder, bad inputs."""

import json
import shutil

import numpy as np
import pytest

from facedetail.acquisition.reconstruct import ReconParams, reconstruct
from facedetail.cli import main
from facedetail.errors import InputError
from facedetail.formats.capture_format import read_capture
from facedetail.formats.recon_format import Reconstruction

SIZE = 192


@pytest.fixture(scope="module")
def dataset(sphere_dataset):
    return sphere_dataset


def test_reconstruct_never_needs_the_truth(dataset, tmp_path):
    hidden = tmp_path / "truth_elsewhere"
    shutil.move(dataset / "truth", hidden)  # the method must not notice
    try:
        cap = read_capture(dataset)
        doc = reconstruct(cap, ReconParams(method="thesis", uv_size=64), tmp_path / "recon")
    finally:
        shutil.move(hidden, dataset / "truth")
    truth = json.loads((dataset / "truth" / "truth.json").read_text())
    recon = Reconstruction(tmp_path / "recon")
    assert recon.expressions == cap.all_expressions
    for e in recon.expressions:
        est, found = recon.markers(e)
        true = np.asarray(truth["expressions"][e]["markers_mm"])
        assert found.sum() >= 4, doc["expressions"][e]["degradations"]
        err = np.linalg.norm(est[found] - true[found], axis=1)
        assert err.max() < 1.5, f"{e}: triangulated markers off by up to {err.max():.2f} mm"
        layers = recon.layers(e, "uv")
        assert layers["ndm"].shape == (64, 64, 3) and layers["valid"].any()
        n = recon.layers(e, "center")
        assert np.isfinite(n["normal"]).all() and np.isfinite(n["ndm"]).all()
        unit = np.linalg.norm(n["normal"][n["valid"]], axis=1)
        np.testing.assert_allclose(unit, 1.0, atol=1e-4)
    # the neutral's NDM is zero by definition
    assert np.abs(recon.layers(cap.neutral, "uv")["ndm"]).max() == 0.0


def test_failed_reconstruction_leaves_the_old_one(dataset, tmp_path):
    out = tmp_path / "recon"
    reconstruct(read_capture(dataset), ReconParams(uv_size=32), out)
    before = (out / "reconstruction.json").read_bytes()
    bad = tmp_path / "bad"
    shutil.copytree(dataset, bad, ignore=shutil.ignore_patterns("truth"))
    img = np.zeros((SIZE, SIZE, 3), np.uint8)
    from facedetail.formats.images import write_png
    write_png(bad / "frames" / "brows_up" / "center.png", img)
    with pytest.raises(InputError, match="all black"):
        reconstruct(read_capture(bad), ReconParams(uv_size=32), out)
    assert (out / "reconstruction.json").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".recon")) in ([], [
        ".recon.lockdir"])


def test_light_behind_the_head_is_refused(dataset, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(dataset, bad, ignore=shutil.ignore_patterns("truth"))
    doc = json.loads((bad / "capture.json").read_text())
    doc["light"]["position_mm"] = [0.0, 100.0, -700.0]
    (bad / "capture.json").write_text(json.dumps(doc))
    rc = main(["reconstruct", str(bad), "--out", str(tmp_path / "r")])
    assert rc == 2 and not (tmp_path / "r").exists()


def test_unknown_method_is_a_clear_error(dataset, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["reconstruct", str(dataset), "--out", str(tmp_path / "r"), "--method", "magic"])
    assert "invalid choice: 'magic'" in capsys.readouterr().err


def test_a_reconstructor_factory_that_does_not_exist_is_one_clear_error():
    """reconstruct.make_reconstructor: a harness names its Reconstructor "module:callable";
    a wrong name is an InputError naming the field, not an ImportError from a worker."""
    from facedetail.acquisition.reconstruct import make_reconstructor
    from facedetail.errors import InputError

    for bad in ("no.such.module:Thing", "facedetail.acquisition.reconstruct:NoSuchClass"):
        with pytest.raises(InputError, match="reconstructor"):
            make_reconstructor(None, None, bad)
