"""The HTML report: parses, holds the right numbers, embeds images and SVG plots, escapes text."""

import base64
import re
from html.parser import HTMLParser

import cv2
import numpy as np
import pytest

from facedetail.errors import InputError
from facedetail.images import srgb_to_linear
from validation.metrics_normals import angular_error_deg, angular_stats
from validation.report_html import (NOT_SCORED_RGB, VIRIDIS, heatmap, render_report_html,
                                    split_method, write_report_html)
from validation.report_json import flatten

MAGENTA = (255, 0, 255)


class PageParser(HTMLParser):
    """Collects the report's tables (rows with their cells), images, SVG bars and texts."""

    def __init__(self):
        super().__init__()
        self.tables, self.images, self.bars, self.tags = [], [], [], []
        self._row = self._cell = None
        self.text = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        if tag == "table":
            self.tables.append({"group": a.get("data-group"), "kind": a.get("data-kind"),
                                "columns": [], "rows": {}})
        elif tag == "tr" and "data-metric" in a:
            self._row = self.tables[-1]["rows"].setdefault(a["data-metric"], [])
        elif tag == "td" and self._row is not None:
            self._cell = {"value": a.get("data-value"), "class": a.get("class"), "text": ""}
            self._row.append(self._cell)
        elif tag == "th" and a.get("scope") == "col":
            self.tables[-1]["columns"].append("")
            self._cell = "col"
        elif tag == "img":
            self.images.append(a)
        elif tag == "rect" and "height" in a and not a.get("fill", "url").startswith("url"):
            self.bars.append(a)

    def handle_endtag(self, tag):
        if tag == "tr":
            self._row = None
        if tag in ("td", "th"):
            self._cell = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell == "col":
            self.tables[-1]["columns"][-1] += data
        elif isinstance(self._cell, dict):
            self._cell["text"] += data


def sample_report():
    """A small two-method report built from metric functions on synthetic normals."""
    rng = np.random.default_rng(0)
    t = 48
    yy, xx = np.mgrid[-1:1:t * 1j, -1:1:t * 1j]
    mask = xx ** 2 + yy ** 2 < 0.8
    n = np.dstack([xx, yy, np.ones_like(xx)])
    nested, maps = {"dataset": {"markers": {"count": 40}}}, {}
    for method, sigma in (("thesis", 0.08), ("improved", 0.03)):
        err = angular_error_deg(n + rng.normal(0, sigma, n.shape), n)
        maps[method] = (err, mask)
        nested[method] = {"normals": {"skin": {"angular_error_deg": angular_stats(err[mask])}},
                          "markers": {"error_mm": {"rms": 0.4 + sigma, "count": 40}}}
    swatch = np.zeros((24, 32, 3), np.uint8)
    swatch[:] = MAGENTA
    gray = np.linspace(0, 1, 24 * 32).reshape(24, 32)
    return {"title": "Report <script>alert(1)</script> & co",
            "metrics": flatten(nested), "methods": ["thesis", "improved"],
            "metadata": {"seed": 3, "dataset_hash": "sha256:<x>", "versions": {"numpy": "2"}},
            "better": {"*.median": "lower"},
            "heatmaps": {"Angular error": {"vmax": 15.0, "unit": "degrees", "maps": maps}},
            "images": {"Renders": {"truth": swatch, "gray float": gray}},
            "plots": [{"title": "By region", "kind": "bar", "categories": ["skin", "lip", "brow"],
                       "series": {"thesis": [1.0, 2.0, 4.0], "improved": [0.5, None, 3.0]},
                       "ylabel": "deg"},
                      {"title": "By expression", "kind": "line", "categories": ["a", "b"],
                       "series": {"thesis": [1.0, 2.0]}}],
            "tables": {"Timings": {"columns": ["stage", "s"], "rows": [["sfs <fast>", 1.5]]}}}


def parse(text: str) -> PageParser:
    p = PageParser()
    p.feed(text)
    p.close()
    return p


def test_tables_hold_every_metric_with_the_right_numbers():
    rep = sample_report()
    page = parse(render_report_html(rep))
    seen = set()
    for table in page.tables:
        if table["kind"] is None:
            continue
        columns = table["columns"][1:]
        for row, cells in table["rows"].items():
            for column, cell in zip(columns, cells):
                if cell["class"] == "missing":
                    continue
                name = f"{column}.{row}" if table["kind"] == "methods" else row
                value = rep["metrics"][name]
                assert float(cell["value"]) == value, name       # exact, via data-value
                shown = float(cell["text"])                      # 4 significant digits
                assert shown == pytest.approx(value, rel=5e-4, abs=1e-12), name
                seen.add(name)
    assert seen == set(rep["metrics"])
    methods_tables = [t for t in page.tables if t["kind"] == "methods"]
    assert {t["group"] for t in methods_tables} == {"markers", "normals"}
    assert all(t["columns"] == ["metric", "thesis", "improved"] for t in methods_tables)


def test_best_method_is_marked_where_the_direction_is_known():
    rep = sample_report()
    page = parse(render_report_html(rep))
    normals = next(t for t in page.tables if t["group"] == "normals" and t["kind"] == "methods")
    median = normals["rows"]["normals.skin.angular_error_deg.median"]
    assert [c["class"] for c in median] == [None, "best"]            # improved has lower error
    assert all(c["class"] is None for c in normals["rows"]["normals.skin.angular_error_deg.p90"])


def test_images_are_embedded_png_data_uris_with_the_given_pixels():
    rep = sample_report()
    page = parse(render_report_html(rep))
    assert len(page.images) == 4                                     # 2 heat maps, 2 images
    decoded = []
    for img in page.images:
        assert img["src"].startswith("data:image/png;base64,")
        buf = np.frombuffer(base64.b64decode(img["src"].split(",", 1)[1]), np.uint8)
        decoded.append(cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB))
    err, mask = rep["heatmaps"]["Angular error"]["maps"]["thesis"]
    np.testing.assert_array_equal(decoded[0], heatmap(err, mask, 15.0))
    np.testing.assert_array_equal(decoded[2], rep["images"]["Renders"]["truth"])
    gray = rep["images"]["Renders"]["gray float"]
    np.testing.assert_array_equal(decoded[3][..., 1], np.round(gray * 255).astype(np.uint8))
    assert int(page.images[2]["width"]) >= 192                       # small images scaled up


def test_bar_heights_are_proportional_to_the_values():
    page = parse(render_report_html(sample_report()))
    thesis = [float(b["height"]) for b in page.bars if b["fill"] == "#0072B2"
              and float(b["width"]) > 12]                            # bars, not the legend swatch
    assert len(thesis) == 3
    assert thesis[1] / thesis[0] == pytest.approx(2.0, rel=0.02)
    assert thesis[2] / thesis[0] == pytest.approx(4.0, rel=0.02)
    improved = [b for b in page.bars if b["fill"] == "#E69F00" and float(b["width"]) > 12]
    assert len(improved) == 2                                        # None draws no bar


def test_text_is_escaped_and_page_is_self_contained_and_deterministic(tmp_path):
    rep = sample_report()
    text = render_report_html(rep)
    page = parse(text)
    assert "script" not in page.tags                                 # the title's <script> is text
    assert "Report <script>alert(1)</script> & co" in "".join(page.text)
    assert "sfs <fast>" in "".join(page.text) and "sha256:<x>" in "".join(page.text)
    assert not re.search(r'(src|href)="(?!data:|#)', text)           # nothing fetched from outside
    write_report_html(tmp_path / "r" / "report.html", rep)
    write_report_html(tmp_path / "again.html", rep)
    assert (tmp_path / "r" / "report.html").read_bytes() == (tmp_path / "again.html").read_bytes()
    assert (tmp_path / "r" / "report.html").read_text(encoding="utf-8") == text


def test_heatmap_colours_scale_and_mask():
    err = np.array([[0.0, 5.0, 10.0, 50.0], [2.0, np.nan, 1.0, 1.0]])
    mask = np.array([[True, True, True, True], [True, False, True, True]])
    img = heatmap(err, mask, vmax=10.0)
    assert img.dtype == np.uint8 and img.shape == (2, 4, 3)
    np.testing.assert_array_equal(img[0, 0], VIRIDIS[0])
    np.testing.assert_array_equal(img[0, 2], VIRIDIS[255])
    np.testing.assert_array_equal(img[0, 3], VIRIDIS[255])            # saturates above vmax
    np.testing.assert_array_equal(img[1, 1], NOT_SCORED_RGB)
    # perceptual: lightness grows steadily with the error (CIE L* of the sRGB colours)
    y = srgb_to_linear(VIRIDIS / 255.0) @ np.array([0.2126, 0.7152, 0.0722])
    lightness = 116 * np.cbrt(y) - 16
    assert (np.diff(lightness[::8]) > 0).all()
    with pytest.raises(InputError, match="err: non-finite"):
        heatmap(err, None, 10.0)
    with pytest.raises(InputError, match="vmax"):
        heatmap(np.zeros((2, 2)), None, 0.0)


def test_method_segment_is_found_anywhere_in_the_name():
    methods = ["thesis", "improved"]
    assert split_method("thesis.normals.skin.median", methods) == ("thesis", "normals.skin.median")
    assert split_method("normals.improved.skin.median", methods) == ("improved", "normals.skin.median")
    assert split_method("dataset.markers.count", methods) == (None, "dataset.markers.count")


def test_bad_report_input():
    with pytest.raises(InputError, match="report: expected a dict with at least 'metrics'"):
        render_report_html({"methods": []})
    with pytest.raises(InputError, match="plots\\[0\\].kind"):
        render_report_html({"metrics": {}, "plots": [{"kind": "pie"}]})
    with pytest.raises(InputError, match="a.b: expected a finite"):
        render_report_html({"metrics": {"a.b": float("nan")}})
