"""report.json: flattening, reproducible bytes, metadata, and reading back with clear errors."""

import json
import re

import numpy as np
import pytest

from facedetail.errors import InputError
from validation.report.report_json import (
    SCHEMA_VERSION,
    flatten,
    git_revision,
    package_versions,
    read_report_json,
    report_metadata,
    write_report_json,
)
from validation.scoring.metrics_normals import angular_stats


def _nested():
    err = np.array([1.0, 2.0, 3.0, 12.0])
    return {"normals": {"skin": {"angular_error_deg": angular_stats(err)},
                        "lip": {"angular_error_deg": angular_stats(np.zeros(0))}},
            "markers.error_mm": {"rms": np.float32(0.25), "count": np.int64(40)}}


def test_flatten_gives_sorted_dotted_names_of_floats():
    flat = flatten(_nested())
    assert flat["normals.skin.angular_error_deg.median"] == 2.5
    assert flat["normals.skin.angular_error_deg.under_5deg"] == 0.75
    assert flat["normals.lip.angular_error_deg.count"] == 0.0
    assert "normals.lip.angular_error_deg.mean" not in flat          # empty region: count only
    assert flat["markers.error_mm.rms"] == 0.25 and flat["markers.error_mm.count"] == 40.0
    assert list(flat) == sorted(flat)
    assert all(type(v) is float for v in flat.values())
    assert flatten(flat) == flat                                      # flat stays flat


@pytest.mark.parametrize("bad, where", [
    ({"a": {"b": float("nan")}}, "a.b"),
    ({"a": {"b": float("inf")}}, "a.b"),
    ({"a": {"b": None}}, "a.b"),
    ({"a": {"b": True}}, "a.b"),
    ({"a": {"b": "1.0"}}, "a.b"),
])
def test_flatten_rejects_non_numbers_naming_the_path(bad, where):
    with pytest.raises(InputError, match=f"^{re.escape(where)}: expected a"):
        flatten(bad)


def test_flatten_rejects_duplicate_and_empty_names():
    with pytest.raises(InputError, match="a.b: the same metric name is produced twice"):
        flatten({"a.b": 1.0, "a": {"b": 2.0}})
    with pytest.raises(InputError, match="bad metric name part"):
        flatten({"a": {"": 1.0}})
    with pytest.raises(InputError, match="bad metric name part"):
        flatten({"a..b": 1.0})


def test_write_read_round_trip_and_identical_bytes(tmp_path):
    flat = flatten(_nested())
    meta = report_metadata(dataset_hash="sha256:abc", seed=7, extra={"methods": ["thesis"]})
    write_report_json(tmp_path / "a" / "report.json", flat, meta)
    write_report_json(tmp_path / "b.json", dict(reversed(list(flat.items()))), meta)
    raw = (tmp_path / "a" / "report.json").read_bytes()
    assert raw == (tmp_path / "b.json").read_bytes()                # order of input irrelevant
    assert b"NaN" not in raw and b"Infinity" not in raw
    back = read_report_json(tmp_path / "a" / "report.json")
    assert back["schema_version"] == SCHEMA_VERSION == 1
    assert back["metrics"] == flat
    assert back["metadata"]["seed"] == 7 and back["metadata"]["methods"] == ["thesis"]
    assert "timestamp" not in back["metadata"]
    assert not list(tmp_path.glob("**/.*"))                        # no temporary file left


def test_write_refuses_non_finite_metrics_and_bad_metadata(tmp_path):
    with pytest.raises(InputError, match=r"report.json: metrics.images.psnr_db: expected a finite"):
        write_report_json(tmp_path / "report.json", {"images.psnr_db": float("inf")}, {})
    with pytest.raises(InputError, match="metadata: not JSON-serialisable"):
        write_report_json(tmp_path / "report.json", {"a": 1.0}, {"x": object()})
    assert not (tmp_path / "report.json").exists()


def test_metadata_versions_git_and_optional_timestamp(tmp_path):
    versions = package_versions()
    assert versions["numpy"] == np.__version__
    assert set(versions) >= {"python", "numpy", "scipy", "mitsuba", "facedetail"}
    rev = report_metadata()["git_revision"]
    assert rev == "unknown" or re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", rev)
    assert git_revision(tmp_path) == "unknown"                      # not a repository
    assert "timestamp" not in report_metadata()
    stamp = report_metadata(timestamp=True)["timestamp"]
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", stamp)
    assert report_metadata(timestamp="2024-01-01")["timestamp"] == "2024-01-01"


def test_read_errors_name_file_and_field(tmp_path):
    p = tmp_path / "report.json"
    with pytest.raises(InputError, match="file not found"):
        read_report_json(p)
    p.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        read_report_json(p)
    p.write_text(json.dumps({"schema_version": SCHEMA_VERSION + 1, "metrics": {}}))
    with pytest.raises(InputError, match="schema_version: written by a newer version"):
        read_report_json(p)
    p.write_text(json.dumps({"schema_version": 1, "metrics": {"a": {"b": 1}}}))
    with pytest.raises(InputError, match="metrics.a: expected a number"):
        read_report_json(p)
    p.write_text(json.dumps({"schema_version": 1, "metrics": {"a": None}}))
    with pytest.raises(InputError, match=f"{re.escape(str(p))}: metrics.a: expected a number"):
        read_report_json(p)
