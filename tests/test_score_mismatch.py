"""A reconstruction scored against a dataset it was not made from is refused with one line
(facedetail.formats.recon_format.check_recon_matches), instead of a numpy broadcasting traceback."""

import json

import pytest
from capture_factory import make_capture

from facedetail.acquisition.reconstruct import ReconParams, recon_doc
from facedetail.cli import main
from facedetail.errors import InputError
from facedetail.formats.capture_format import read_capture
from facedetail.formats.recon_format import (
    Reconstruction,
    check_recon_matches,
    file_hash,
    write_reconstruction_json,
)


@pytest.fixture
def two_datasets(tmp_path):
    """Datasets a and b (different expressions, so different capture.json) and a RECON folder
    whose reconstruction.json is the one facedetail reconstruct writes for a (no expressions)."""
    a, b = tmp_path / "dataset_a", tmp_path / "dataset_b"
    make_capture(a, ("neutral", "smile"))
    make_capture(b, ("neutral", "frown"))
    assert file_hash(a / "capture.json") != file_hash(b / "capture.json")
    recon = tmp_path / "recon_a"
    recon.mkdir()
    write_reconstruction_json(recon, recon_doc(read_capture(a), ReconParams(), {}, 0.0))
    return a, b, recon


def test_the_dataset_a_reconstruction_was_made_from_matches(two_datasets):
    a, _, recon = two_datasets
    check_recon_matches(recon, a)                       # a folder
    check_recon_matches(Reconstruction(recon), a)       # or an open Reconstruction


def test_another_dataset_is_refused_naming_both(two_datasets):
    a, b, recon = two_datasets
    with pytest.raises(InputError) as exc:
        check_recon_matches(recon, b)
    err = exc.value
    assert err.file == str(recon / "reconstruction.json")
    assert err.field == "dataset.capture_hash"
    assert f"made from another dataset: {a.absolute()}" in err.message
    assert f"not {b.absolute()}" in err.message


def test_a_dataset_changed_since_is_refused(two_datasets):
    a, _, recon = two_datasets
    doc = json.loads((a / "capture.json").read_text())
    doc["neutral"] = "smile"
    (a / "capture.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="capture.json has changed since") as exc:
        check_recon_matches(recon, a)
    assert exc.value.field == "dataset.capture_hash" and str(a.absolute()) in exc.value.message


def test_missing_hash_and_missing_dataset_are_input_errors(two_datasets, tmp_path):
    a, _, recon = two_datasets
    with pytest.raises(InputError, match="dataset folder not found"):
        check_recon_matches(recon, tmp_path / "nowhere")
    doc = json.loads((recon / "reconstruction.json").read_text())
    del doc["dataset"]["capture_hash"]
    (recon / "reconstruction.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="required field is missing") as exc:
        check_recon_matches(recon, a)
    assert exc.value.field == "dataset.capture_hash"


def test_score_with_another_datasets_reconstruction_is_one_line(two_datasets, tmp_path, capsys):
    a, b, recon = two_datasets
    rc = main(["score", str(b), str(recon), "--out", str(tmp_path / "report")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err and err.count("\n") == 1, err
    assert err.startswith(f"facedetail score: error: {recon / 'reconstruction.json'}: "
                          "dataset.capture_hash: the reconstruction was made from another "
                          f"dataset: {a.absolute()}"), err
    assert not (tmp_path / "report").exists()
