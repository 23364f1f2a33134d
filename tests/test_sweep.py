"""`facedetail sweep` on Dask: a 2×2 sweep of the tiny preset on a LocalCluster, the table,
plots and page, a rerun that reuses every finished task, retries, and failures reported without
losing the other tasks.

The captures are real (the rig renders each point on the cluster's workers). In most tests the
method stage is a stub evaluator that measures the rig back from each rendered dataset's
capture.json (the light's elevation, the stereo half-angle) and puts it in the headline columns,
so every row can be checked in closed form against the point it belongs to. The last test runs
the real reconstruction and scoring (method thesis only, to stay fast), on the procedural head
package when it is complete, else on the analytic sphere with 10 mm markers (sweep_heads.py).
"""

import csv
import importlib
import json
import logging
import math
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from facedetail.formats.capture_format import is_complete, read_capture
from validation.studies.sweep import SweepOptions, run_sweep
from validation.studies.sweep_cluster import available_cores
from validation.studies.sweep_report import HEADLINE

try:
    _h = importlib.import_module("synthetic_capture.head")
    HEAD_PACKAGE = all(hasattr(_h, a) for a in ("make_head", "PRESETS"))
except ImportError:
    HEAD_PACKAGE = False
HEADS = "synthetic_capture.head" if HEAD_PACKAGE else "synthetic_capture.rig.analytic"

VARY = ["light.elevation_deg=10,30", "cameras.baseline_deg=15,25"]
POINTS = [(10.0, 15.0), (10.0, 25.0), (30.0, 15.0), (30.0, 25.0)]
ELEV, BASE = "markers.triangulation_error_mm.rms", "geometry.coarse_to_true_mm.mean"


def _angle(a, b) -> float:
    return math.degrees(math.acos(np.clip(np.dot(a, b), -1.0, 1.0)))


def rig_geometry(dataset, method, recon_dir):
    """Stub evaluator: the rig as the dataset records it, in the headline columns."""
    cap = read_capture(dataset)
    img = cap.load_image(cap.neutral, "center", "png")  # the render is there and decodes
    return {ELEV: math.degrees(math.asin(-cap.light.direction[1])),
            BASE: _angle(cap.cameras["left"].forward, cap.cameras["center"].forward),
            f"normals.{method}.skin.angular_error_deg.median": float(img.mean()),
            f"ndm_uv.{method}.wrinkle.angular_error_deg.median": float(img.std()),
            f"ndm_uv.{method}.skin.angular_error_deg.median": float(img.max())}


def refuse_elevation_30(dataset, method, recon_dir):
    out = rig_geometry(dataset, method, recon_dir)
    if round(out[ELEV]) == 30:
        raise ValueError("stub refuses elevation 30")
    return out


def fails_first_attempt(dataset, method, recon_dir):
    mark = Path(str(recon_dir) + ".attempted")
    if not mark.exists():
        mark.parent.mkdir(parents=True, exist_ok=True)
        mark.write_text("1")
        raise RuntimeError("stub fails on its first attempt")
    return rig_geometry(dataset, method, recon_dir)


def _opts(**kw):
    return SweepOptions(**{"preset": "tiny", "methods": ("thesis",), "heads": HEADS,
                           "evaluator": rig_geometry, **kw})


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """The 2×2 sweep on the default LocalCluster (sized to this machine)."""
    out = tmp_path_factory.mktemp("sweep") / "grid"
    return out, run_sweep(out, VARY, _opts())


@pytest.fixture(scope="module")
def cluster():
    """An already running cluster, reached like --scheduler tcp://HOST:PORT."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.CRITICAL) as c:
        yield c.scheduler_address


def _seeded(first, tmp_path) -> Path:
    """A new sweep folder holding the first sweep's captures (reused by key, not re-rendered)."""
    out = tmp_path / "sweep"
    shutil.copytree(first[0] / "captures", out / "captures")
    return out


def _by_point(rows):
    return {(r["light.elevation_deg"], r["cameras.baseline_deg"]): r for r in rows}


def test_grid_on_a_local_cluster_writes_one_row_per_point_and_method(first):
    out, res = first
    assert res.counts == {"tasks": 4, "cached": 0, "ran": 4, "ok": 4, "failed": 0, "points": 4,
                          "captures": 4}
    rows = _by_point(res.rows)
    assert sorted(rows) == POINTS and len(res.rows) == 4
    for (elev, base), r in rows.items():
        assert r["status"] == "ok" and r["method"] == "thesis" and r["error"] == ""
        assert r[ELEV] == pytest.approx(elev, abs=1e-4)   # this row's dataset has this rig
        assert r[BASE] == pytest.approx(base, abs=1e-4)
        assert all(math.isfinite(r[c]) for c, _ in HEADLINE)
        assert is_complete(out / "captures" / r["capture_key"])
    assert len({r["capture_key"] for r in res.rows}) == 4
    # the cluster: worker processes sized to the cores, thread pools set per worker
    cl = res.cluster
    cores = available_cores()
    assert cl["workers"] == min(cores, 4) and len(cl["threads"]) == cl["workers"]
    for t in cl["threads"].values():
        assert t["drjit"] == t["cv2"] == cl["threads_per_worker"] == max(1, cores // cl["workers"])
        assert t["OMP_NUM_THREADS"] == str(t["drjit"])
    assert cl["workers"] * cl["threads_per_worker"] <= cores


def test_table_plots_and_page(first):
    out, res = first
    with open(out / "table.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    lines = [json.loads(s) for s in (out / "table.jsonl").read_text().splitlines()]
    assert len(table) == len(lines) == 4
    for t, j, r in zip(table, lines, res.rows):
        assert j == r
        assert float(t[ELEV]) == r[ELEV] and float(t["light.elevation_deg"]) == \
            r["light.elevation_deg"] and t["status"] == "ok"
    svgs = sorted((out / "plots").glob("*.svg"))
    assert len(svgs) == len(HEADLINE) * 2
    ns = "{http://www.w3.org/2000/svg}"
    svg = ET.parse(out / "plots" / f"{ELEV}__light.elevation_deg.svg").getroot()
    assert len(svg.findall(f"{ns}circle")) == 4           # one dot per row
    line = svg.find(f"{ns}polyline").get("points").split()  # mean per elevation: 2 vertices
    assert len(line) == 2 and float(line[0].split(",")[1]) > float(line[1].split(",")[1])
    page = (out / "report.html").read_text()
    assert page.count("<tr>") == 5 and page.count("<svg") == len(svgs)
    assert json.loads((out / "sweep.json").read_text())["last_run"]["counts"] == res.counts


def test_rerun_reuses_every_finished_task(first):
    out = first[0]
    before = {p: p.stat().st_mtime_ns for p in (out / "results").glob("*.json")}
    table = (out / "table.csv").read_bytes()
    again = run_sweep(out, VARY, _opts())
    assert again.counts["ran"] == 0 and again.counts["cached"] == 4
    assert "workers" not in again.cluster                  # no cluster was needed
    assert {p: p.stat().st_mtime_ns for p in (out / "results").glob("*.json")} == before
    assert (out / "table.csv").read_bytes() == table


def test_failed_tasks_are_reported_and_the_others_complete(first, cluster, tmp_path):
    out = _seeded(first, tmp_path)
    res = run_sweep(out, VARY, _opts(scheduler=cluster, drjit_threads=1, retries=0,
                                     evaluator=refuse_elevation_30))
    assert res.counts["ok"] == 2 and res.counts["failed"] == 2
    assert all(t["drjit"] == 1 for t in res.cluster["threads"].values())
    for (elev, base), r in _by_point(res.rows).items():
        if elev == 30:
            assert r["status"] == "failed" and all(r[c] is None for c, _ in HEADLINE)
            assert r["error"] == "thesis failed: ValueError: stub refuses elevation 30"
            rec = json.loads((out / "results" / f"{r['task_key']}.json").read_text())
            assert rec["status"] == "failed" and "stub refuses" in rec["error"]
        else:
            assert r["status"] == "ok" and r[ELEV] == pytest.approx(10, abs=1e-4)
    page = (out / "report.html").read_text()
    assert "Failed tasks" in page and page.count("stub refuses elevation 30") == 2
    # a rerun runs only the failed tasks
    again = run_sweep(out, VARY, _opts(scheduler=cluster))
    assert again.counts == {**again.counts, "ran": 2, "cached": 2, "ok": 4, "failed": 0}


def test_a_failing_task_is_retried(first, cluster, tmp_path):
    out = _seeded(first, tmp_path)
    res = run_sweep(out, VARY, _opts(scheduler=cluster, retries=1, evaluator=fails_first_attempt))
    assert res.counts["ok"] == 4
    assert len(list((out / "recon").glob("*.attempted"))) == 4   # each failed once first
    out2 = _seeded(first, tmp_path / "no_retry")
    res = run_sweep(out2, VARY, _opts(scheduler=cluster, retries=0,
                                      evaluator=fails_first_attempt))
    assert res.counts["failed"] == 4
    assert {r["error"] for r in res.rows} == {"thesis failed: RuntimeError: stub fails on its "
                                              "first attempt"}


def test_a_failed_capture_fails_its_methods_only(first, cluster, tmp_path):
    out = _seeded(first, tmp_path)
    blocked = _by_point(first[1].rows)[(30.0, 25.0)]["capture_key"]
    shutil.rmtree(out / "captures" / blocked)
    (out / "captures" / blocked).write_text("not a folder")   # the capture cannot be written
    res = run_sweep(out, VARY, _opts(scheduler=cluster, retries=0,
                                     methods=("thesis", "coarse_guided")))
    assert len(res.rows) == 8 and res.counts["ok"] == 6 and res.counts["failed"] == 2
    for r in res.rows:
        if r["capture_key"] == blocked:
            assert r["status"] == "failed" and r["error"].startswith("capture failed: ")
        else:
            assert r["status"] == "ok" and r[BASE] == pytest.approx(r["cameras.baseline_deg"],
                                                                    abs=1e-4)


def test_real_pipeline_2x2_tiny_sweep(tmp_path):
    out = tmp_path / "real"
    opts = SweepOptions(preset="tiny", methods=("thesis",),
                        heads="synthetic_capture.head" if HEAD_PACKAGE else "sweep_heads")
    res = run_sweep(out, VARY, opts)
    assert res.counts["ok"] == 4, [r["error"] for r in res.rows]
    for r in res.rows:
        assert all(math.isfinite(r[c]) for c, _ in HEADLINE), r
        assert all(0 <= r[c] <= 180 for c, _ in HEADLINE if "_deg" in c), r
        assert r["markers.triangulation_error_mm.rms"] < 3.0, r   # sub-pixel-ish at 2.4 mm/px
        assert (out / "recon" / r["task_key"] / "COMPLETE").is_file()
    again = run_sweep(out, VARY, opts)
    assert again.counts["ran"] == 0 and again.rows == res.rows
