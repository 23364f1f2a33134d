"""Several methods reconstructed at once in worker processes
(facedetail.acquisition.reconstruct_workers):
the same files as each method reconstructed alone, and a failing worker is one clear error."""

import json
import os
import shutil

import cv2
import numpy as np
import pytest

from facedetail.acquisition.reconstruct import ReconParams, reconstruct
from facedetail.acquisition.reconstruct_workers import deal, reconstruct_methods, rss_mb
from facedetail.errors import FaceDetailError
from facedetail.formats.capture_format import read_capture

METHODS = ("thesis", "coarse_guided_cone")


def _params():
    return [ReconParams(method=m, uv_size=64) for m in METHODS]


def _without_timings(doc):
    if isinstance(doc, dict):
        return {k: _without_timings(v) for k, v in doc.items() if k != "timings"}
    return doc


@pytest.mark.parametrize("workers", [1, 2])
def test_shared_front_end_gives_each_methods_own_files(sphere_dataset, tmp_path, workers):
    cap = read_capture(sphere_dataset)
    for p in _params():
        reconstruct(cap, p, tmp_path / f"alone_{p.method}")
    peak = {}
    docs = reconstruct_methods(sphere_dataset, _params(),
                               [tmp_path / f"recon_{m}" for m in METHODS], workers, peak)
    for m in METHODS:
        alone, shared = tmp_path / f"alone_{m}", tmp_path / f"recon_{m}"
        files = sorted(p.relative_to(alone) for p in alone.rglob("*") if p.is_file())
        assert files == sorted(p.relative_to(shared) for p in shared.rglob("*") if p.is_file())
        for f in files:
            if f.name != "reconstruction.json":
                assert (alone / f).read_bytes() == (shared / f).read_bytes(), f
        a = json.loads((alone / "reconstruction.json").read_text())
        b = json.loads((shared / "reconstruction.json").read_text())
        assert _without_timings(a) == _without_timings(b) == _without_timings(
            {"schema_version": b["schema_version"], **docs[m]})
    if workers == 2:
        assert peak["worker0"] > 50 and peak["worker1"] > 50
        assert peak["all_at_once"] > 50
    assert 0 < rss_mb(os.getpid(), "Pss") <= rss_mb(os.getpid(), "VmRSS") <= rss_mb(os.getpid())


def test_the_expressions_are_dealt_out_once_each(sphere_dataset):
    cap = read_capture(sphere_dataset)
    shares = deal(cap, ReconParams(), 2)
    flat = [e for s in shares for e in s]
    assert shares[0][0] == cap.neutral and sorted(flat) == sorted(cap.all_expressions)
    # every worker computes the neutral (each NDM needs it): the others are what is shared out
    others = [[e for e in s if e != cap.neutral] for s in shares]
    assert len(flat) == len(set(flat)) and abs(len(others[0]) - len(others[1])) <= 1
    many = deal(cap, ReconParams(), 50)          # no worker for the neutral alone
    assert len(many) == len(cap.all_expressions) - 1 and many[0][0] == cap.neutral


def test_a_failing_worker_is_one_clear_error(sphere_dataset, tmp_path):
    """A broken frame in the second worker's share stops the stage with that worker's own error
    line; the RECON folders already there are left as they were, nothing half-written."""
    ds = tmp_path / "dataset"
    shutil.copytree(sphere_dataset, ds)
    cap = read_capture(ds)
    victim = deal(cap, ReconParams(), 2)[1][0]
    frame = cap.frame_path(victim, "left", "png")
    img = cv2.imread(str(frame), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(frame), np.zeros_like(img))         # a readable frame, but all black
    outs = [tmp_path / f"recon_{m}" for m in METHODS]
    for o in outs:
        o.mkdir()
        (o / "earlier.txt").write_text("kept")
    with pytest.raises(FaceDetailError) as info:
        reconstruct_methods(ds, _params(), outs, workers=2)
    msg = str(info.value)
    assert "reconstruct worker 2 of 2" in msg and str(frame) in msg, msg
    assert "Traceback" not in msg
    for o in outs:
        assert [p.name for p in o.iterdir()] == ["earlier.txt"]
    assert not any(".partial-" in p.name for p in tmp_path.iterdir())
