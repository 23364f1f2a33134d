"""``facedetail compare``: regression gating of a report against a reference, from the command
line (validation/compare_cli.py on validation/report/regression.py)."""

import json
import subprocess
import sys

import pytest

from facedetail.cli import main
from validation.report.regression import read_tolerances, write_tolerances
from validation.report.report_json import write_report_json

REF = {"normals.thesis.skin.angular_error_deg.median": 2.31,     # lower is better
       "normals.thesis.skin.angular_error_deg.under_5": 0.84,    # higher is better
       "relight.thesis.psnr_db": 31.5,                           # higher is better
       "markers.count": 40.0}                                    # direction unknown


def write_report(path, metrics):
    write_report_json(path, metrics, {"seed": 0})
    return str(path)


def compare(capsys, *args):
    rc = main(["compare", *map(str, args)])
    out, err = capsys.readouterr()
    return rc, out, err


def line_of(out: str, name: str) -> str:
    lines = [ln for ln in out.splitlines() if name in ln]
    assert len(lines) == 1, out
    return lines[0]


def test_identical_reports_pass(tmp_path, capsys):
    ref = write_report(tmp_path / "ref.json", REF)
    rc, out, err = compare(capsys, ref, write_report(tmp_path / "new.json", REF))
    assert rc == 0, out + err
    assert "OK: no regression in 4 metrics" in out
    assert not any(w in out for w in ("worse", "better ", "missing", "FAIL"))


def test_worse_metric_beyond_tolerance_fails_and_its_line_says_so(tmp_path, capsys):
    ref = write_report(tmp_path / "ref.json", REF)
    new = write_report(tmp_path / "new.json",
                       {**REF, "normals.thesis.skin.angular_error_deg.median": 2.52})
    rc, out, _ = compare(capsys, ref, new)
    assert rc == 1
    line = line_of(out, "angular_error_deg.median")
    assert line.startswith("worse")
    assert "reference 2.31" in line and "current 2.52" in line and "diff +0.21" in line
    assert "tolerance 2.31e-06" in line                  # the default: relative 1e-6
    assert "FAIL: 1 regression(s) (1 worse)" in out


def test_improvements_are_listed_as_better_and_pass(tmp_path, capsys):
    ref = write_report(tmp_path / "ref.json", REF)
    new = write_report(tmp_path / "new.json",
                       {**REF, "normals.thesis.skin.angular_error_deg.median": 2.0,
                        "normals.thesis.skin.angular_error_deg.under_5": 0.9,
                        "relight.thesis.psnr_db": 32.0})
    rc, out, _ = compare(capsys, ref, new)
    assert rc == 0, out
    for name, ref_v, cur in (("angular_error_deg.median", "2.31", "2"),
                             ("under_5", "0.84", "0.9"), ("psnr_db", "31.5", "32")):
        line = line_of(out, name)
        assert line.startswith("better") and f"reference {ref_v}," in line
        assert f"current {cur} " in line
    assert "3 better beyond tolerance" in out and out.rstrip().splitlines()[-1].startswith("OK")


def test_psnr_drop_is_worse_and_unknown_direction_fails_as_changed(tmp_path, capsys):
    ref = write_report(tmp_path / "ref.json", REF)
    new = write_report(tmp_path / "new.json",
                       {**REF, "relight.thesis.psnr_db": 30.0, "markers.count": 41.0})
    rc, out, _ = compare(capsys, ref, new)
    assert rc == 1
    assert line_of(out, "psnr_db").startswith("worse")
    count = line_of(out, "markers.count")
    assert count.startswith("changed") and "direction unknown" in count
    assert "2 regression(s) (1 changed, 1 worse)" in out


def test_disappeared_metric_fails_and_new_metrics_are_counted(tmp_path, capsys):
    ref = write_report(tmp_path / "ref.json", REF)
    cur = {k: v for k, v in REF.items() if k != "markers.count"}
    cur.update({f"new.metric_{i:02d}": float(i) for i in range(12)})
    rc, out, _ = compare(capsys, ref, write_report(tmp_path / "new.json", cur))
    assert rc == 1
    line = line_of(out, "markers.count")
    assert line.startswith("missing") and "reference 40" in line
    new_line = line_of(out, "new: ")
    assert new_line.startswith("new: 12 metric(s)") and "new.metric_00" in new_line
    assert "and 2 more" in new_line and "new.metric_11" not in new_line
    assert "1 missing" in out


def test_non_finite_value_fails(tmp_path, capsys):
    ref = write_report(tmp_path / "ref.json", REF)
    doc = json.loads((tmp_path / "ref.json").read_text())
    doc["metrics"]["relight.thesis.psnr_db"] = float("nan")      # json writes NaN
    (tmp_path / "nan.json").write_text(json.dumps(doc))
    rc, out, _ = compare(capsys, ref, tmp_path / "nan.json")
    assert rc == 1
    assert line_of(out, "psnr_db").startswith("not finite")


def test_tolerance_file_loosens_a_failure_into_a_pass(tmp_path, capsys):
    ref = write_report(tmp_path / "ref.json", REF)
    new = write_report(tmp_path / "new.json",
                       {**REF, "normals.thesis.skin.angular_error_deg.median": 2.4,
                        "markers.count": 40.5})
    assert compare(capsys, ref, new)[0] == 1
    tol = tmp_path / "tol.json"
    tol.write_text(json.dumps({"normals.*.angular_error_deg.median": 0.1, "markers.count": 1}))
    rc, out, _ = compare(capsys, ref, new, "--tolerances", tol)
    assert rc == 0, out
    assert "OK: no regression" in out
    tol.write_text(json.dumps({"normals.*.angular_error_deg.median": 0.05, "markers.count": 1}))
    rc, out, _ = compare(capsys, ref, new, "--tolerances", tol)
    assert rc == 1 and "tolerance 0.05;" in line_of(out, "angular_error_deg.median")


def test_written_tolerances_from_seeds_gate_the_next_report(tmp_path, capsys):
    seeds = [write_report(tmp_path / f"s{i}.json",
                          {**REF, "relight.thesis.psnr_db": 31.5 + 0.1 * i,
                           "markers.count": 40.0})
             for i in range(3)]
    tol = tmp_path / "tol.json"
    rc, out, err = compare(capsys, "--write-tolerances", tol, *seeds,
                           "--floor", "*.under_*=0.01")
    assert rc == 0, err
    assert f"wrote {tol}: tolerances of 4 metrics from 3 reports" in out
    written = read_tolerances(tol)
    assert written["relight.thesis.psnr_db"] == pytest.approx(3 * 0.2)
    assert written["normals.thesis.skin.angular_error_deg.under_5"] == 0.01   # the floor
    assert written["markers.count"] == 1e-9                                    # the default floor
    within = write_report(tmp_path / "within.json", {**REF, "relight.thesis.psnr_db": 31.2})
    beyond = write_report(tmp_path / "beyond.json", {**REF, "relight.thesis.psnr_db": 30.8})
    assert compare(capsys, seeds[0], within, "--tolerances", tol)[0] == 0
    rc, out, _ = compare(capsys, seeds[0], beyond, "--tolerances", tol)
    assert rc == 1 and line_of(out, "psnr_db").startswith("worse")


def test_write_tolerances_keeps_order_and_refuses_bad_values(tmp_path):
    path = tmp_path / "tol.json"
    write_tolerances(path, {"z.exact": 0.5, "a.*": 0.1})
    assert list(json.loads(path.read_text())) == ["z.exact", "a.*"]   # patterns are tried in order
    assert read_tolerances(path) == {"z.exact": 0.5, "a.*": 0.1}
    from facedetail.errors import InputError
    with pytest.raises(InputError, match="a.b: expected an absolute tolerance"):
        write_tolerances(tmp_path / "bad.json", {"a.b": -1.0})
    assert not (tmp_path / "bad.json").exists()


def test_help_says_improvements_do_not_fail():
    out = subprocess.run([sys.executable, "-m", "facedetail.cli", "compare", "--help"],
                         capture_output=True, text=True)
    assert out.returncode == 0
    text = " ".join(out.stdout.split())
    assert "improvement beyond tolerance is listed as \"better\" but does NOT fail" in text
    assert "--write-tolerances OUT" in text and "--tolerances FILE" in text


def _bad_inputs(tmp_path):
    good = write_report(tmp_path / "good.json", REF)
    (tmp_path / "notjson.json").write_text("{not json")
    (tmp_path / "notreport.json").write_text(json.dumps({"hello": 1}))
    (tmp_path / "list.json").write_text(json.dumps([1, 2]))
    (tmp_path / "textmetric.json").write_text(json.dumps(
        {"schema_version": 1, "metrics": {"a.b": "high"}}))
    (tmp_path / "tol_text.json").write_text(json.dumps({"relight.*": "0.1"}))
    (tmp_path / "tol_list.json").write_text(json.dumps([0.1]))
    missing = str(tmp_path / "missing.json")
    return {
        "missing reference": ([missing, good], missing, "file not found"),
        "missing report": ([good, missing], missing, "file not found"),
        "not JSON": ([good, str(tmp_path / "notjson.json")], "notjson.json", "not valid JSON"),
        "not a report": ([good, str(tmp_path / "notreport.json")], "notreport.json",
                         'not a report (expected a report.json'),
        "a list": ([str(tmp_path / "list.json"), good], "list.json", "got a JSON list"),
        "text metric": ([good, str(tmp_path / "textmetric.json")],
                        "textmetric.json: metrics.a.b", "expected a number"),
        "missing tolerances": ([good, good, "--tolerances", missing], missing, "file not found"),
        "text tolerance": ([good, good, "--tolerances", str(tmp_path / "tol_text.json")],
                           "tol_text.json: relight.*", "expected an absolute tolerance"),
        "tolerances not a map": ([good, good, "--tolerances", str(tmp_path / "tol_list.json")],
                                 "tol_list.json", "expected a JSON object"),
        "three files": ([good, good, good], "expected two files", "--write-tolerances"),
        "one seed": (["--write-tolerances", str(tmp_path / "t.json"), good],
                     "two or more reports", "got 1"),
        "bad floor": (["--write-tolerances", str(tmp_path / "t.json"), good, good,
                       "--floor", "x=abc"], "--floor", "'x=abc'"),
    }


BAD_INPUTS = ("missing reference", "missing report", "not JSON", "not a report", "a list",
              "text metric", "missing tolerances", "text tolerance", "tolerances not a map",
              "three files", "one seed", "bad floor")


@pytest.mark.parametrize("case", BAD_INPUTS)
def test_bad_input_is_one_line_naming_the_file(tmp_path, capsys, case):
    args, where, what = _bad_inputs(tmp_path)[case]
    rc, out, err = compare(capsys, *args)
    assert rc == 2, (out, err)
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("facedetail compare: error: "), err
    assert where in err and what in err, err
    assert not (tmp_path / "t.json").exists()


def test_every_bad_input_case_is_run(tmp_path):
    assert set(BAD_INPUTS) == set(_bad_inputs(tmp_path))


def test_bad_input_through_the_console_script(tmp_path):
    (tmp_path / "notjson.json").write_text("]")
    good = write_report(tmp_path / "good.json", REF)
    out = subprocess.run([sys.executable, "-m", "facedetail.cli", "compare", good,
                          str(tmp_path / "notjson.json")], capture_output=True, text=True)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.startswith(f"facedetail compare: error: {tmp_path / 'notjson.json'}: "
                                 "not valid JSON"), out.stderr
