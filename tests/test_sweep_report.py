"""The sweep's table, plots and page from known rows: CSV / JSON-lines round trips, one dot per
finished row, the mean line of a grid parameter at the right height, categories for words,
no mean line for random samples, and the same bytes for the same data."""

import csv
import io
import json
import xml.etree.ElementTree as ET
from types import SimpleNamespace

import pytest

from validation.studies.sweep_params import parse_vary
from validation.studies.sweep_report import (
    HEADLINE,
    columns,
    metric_plot_svg,
    table_csv,
    table_jsonl,
    table_rows,
    write_sweep_report,
)

NS = "{http://www.w3.org/2000/svg}"
M = "normals.skin.angular_error_deg.median"


def _plan(tmp_path, specs, points, methods=("thesis", "coarse_guided")):
    axes = [parse_vary(s, "tiny") for s in specs]
    pts = [SimpleNamespace(index=i, values=v, capture_key=f"c{i}") for i, v in enumerate(points)]
    keys = {(p.capture_key, m): f"{p.capture_key}-{m}" for p in pts for m in methods}
    return SimpleNamespace(out=tmp_path, axes=axes, points=pts, methods=list(methods),
                           opts=SimpleNamespace(preset="tiny", seed=0, samples=None,
                                                sample_seed=0),
                           task_key=lambda p, m: keys[(p.capture_key, m)])


def _records(plan, value, fail=()):
    out = {}
    for p in plan.points:
        for m in plan.methods:
            key = plan.task_key(p, m)
            if (p.index, m) in fail:
                out[key] = {"status": "failed", "error": "boom"}
            else:
                out[key] = {"status": "ok", "seconds": 1.0, "metrics": {
                    name.format(m=m): value(p.values, m) for _, name in HEADLINE}}
    return out


def _grid(tmp_path):
    plan = _plan(tmp_path, ["light.elevation_deg=10,30", "skin.model=lambert,subsurface"],
                 [{"light.elevation_deg": e, "skin.model": s}
                  for e in (10.0, 30.0) for s in ("lambert", "subsurface")])

    def value(v, m):
        return v["light.elevation_deg"] / 10 + (v["skin.model"] == "subsurface") \
            + (m == "coarse_guided") * 0.5
    return plan, table_rows(plan, _records(plan, value, fail={(3, "thesis")}))


def test_rows_and_their_csv_and_jsonl_round_trips(tmp_path):
    _, rows = _grid(tmp_path)
    assert len(rows) == 8 and [r["method"] for r in rows[:2]] == ["thesis", "coarse_guided"]
    assert rows[0][M] == 1.0 and rows[3][M] == 1.5 + 1.0
    bad = rows[6]
    assert bad["status"] == "failed" and bad["error"] == "boom" and bad[M] is None
    cols = columns(["light.elevation_deg", "skin.model"])
    back = list(csv.DictReader(io.StringIO(table_csv(rows, cols))))
    assert [float(b[M]) if b[M] else None for b in back] == [r[M] for r in rows]
    assert [b["skin.model"] for b in back] == [r["skin.model"] for r in rows]
    assert [json.loads(s) for s in table_jsonl(rows, cols).splitlines()] == rows


def test_grid_plot_means_and_categories(tmp_path):
    plan, rows = _grid(tmp_path)
    svg = metric_plot_svg(M, rows, "light.elevation_deg", M, plan.methods, True)
    root = ET.fromstring(svg)
    assert len(root.findall(f"{NS}circle")) == 7          # 8 rows, one failed
    lines = root.findall(f"{NS}polyline")
    assert len(lines) == 2                                 # one mean line per method
    # thesis at elevation 10: mean of 1.0 and 2.0 -> 1.5; at 30: only 3.0 (4.0 failed)
    ys = {float(c.get("cy")): c.find(f"{NS}title").text for c in root.findall(f"{NS}circle")}
    y_of = {t.split(", ")[-1]: y for y, t in ys.items()}
    pts = [tuple(map(float, p.split(","))) for p in lines[0].get("points").split()]
    assert pts[0][1] == pytest.approx((y_of["1"] + y_of["2"]) / 2, abs=0.1)
    assert pts[1][1] == pytest.approx(y_of["3"], abs=0.1)
    cat = ET.fromstring(metric_plot_svg(M, rows, "skin.model", M, plan.methods, False,
                                        ("lambert", "subsurface")))
    labels = [t.text for t in cat.findall(f"{NS}text") if t.get("class") == "cat"]
    assert labels == ["lambert", "subsurface"]
    assert svg == metric_plot_svg(M, rows, "light.elevation_deg", M, plan.methods, True)


def test_samples_plot_has_dots_only_and_empty_plot_says_so(tmp_path):
    pts = [{"sensor.read_noise": float(i)} for i in range(20)]
    plan = _plan(tmp_path, ["sensor.read_noise=0:20"], pts, methods=("thesis",))
    rows = table_rows(plan, _records(plan, lambda v, m: v["sensor.read_noise"]))
    root = ET.fromstring(metric_plot_svg(M, rows, "sensor.read_noise", M, plan.methods, True))
    assert len(root.findall(f"{NS}circle")) == 20 and not root.findall(f"{NS}polyline")
    none = table_rows(plan, _records(plan, lambda v, m: 0.0,
                                     fail={(i, "thesis") for i in range(20)}))
    assert "no finished points" in metric_plot_svg(M, none, "sensor.read_noise", M, ["thesis"],
                                                   True)


def test_written_report(tmp_path):
    plan, rows = _grid(tmp_path)
    files = write_sweep_report(plan, rows, {"tasks": 8, "failed": 1}, {"workers": 2})
    assert len(list(files["plots"].glob("*.svg"))) == len(HEADLINE) * 2
    page = files["html"].read_text()
    assert page.count("<tr>") == 9 and page.count("<svg") == len(HEADLINE) * 2
    assert "point 3 (thesis): boom" in page
