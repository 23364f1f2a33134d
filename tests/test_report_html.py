"""The HTML report: leads with the headline and crops, parses, holds the right numbers, embeds
images and SVG plots, collapses the metric tables under a search box, escapes text."""

import base64
import re
from html.parser import HTMLParser

import cv2
import numpy as np
import pytest

from facedetail.errors import InputError
from facedetail.formats.images import srgb_to_linear
from validation.report.report_html import (
    NOT_SCORED_RGB,
    VIRIDIS,
    heatmap,
    render_report_html,
    split_method,
    write_report_html,
)
from validation.report.report_json import flatten
from validation.report.report_svg import NONE_COLOUR, ORACLE_COLOUR
from validation.scoring.metrics_normals import angular_error_deg, angular_stats

MAGENTA = (255, 0, 255)
CYAN, ORANGE, BLUE = (0, 255, 255), (255, 128, 0), (0, 64, 255)
CROP = 64                          # crop size in px: shown 3x (192 px), five tiles fit a row


class PageParser(HTMLParser):
    """Collects the report's tables (rows with their cells), images, SVG bars and texts, the
    sections in order, the <details> elements and the attributes of every data row."""

    def __init__(self):
        super().__init__()
        self.tables, self.images, self.bars, self.tags = [], [], [], []
        self.sections, self.details, self.row_attrs = [], [], {}
        self._row = self._cell = self._section = self._details = None
        self.text = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        if tag == "section":
            self._section = a.get("id")
            self.sections.append(self._section)
        elif tag == "details":
            self._details = a
            self.details.append(a)
        elif tag == "table":
            self.tables.append({"group": a.get("data-group"), "kind": a.get("data-kind"),
                                "class": a.get("class"), "details": self._details,
                                "section": self._section, "columns": [], "rows": {}})
        elif tag == "tr" and ("data-metric" in a or "data-label" in a):
            key = a.get("data-metric", a.get("data-label"))
            self.row_attrs[key] = a
            self._row = self.tables[-1]["rows"].setdefault(key, [])
        elif tag == "td" and self._row is not None:
            self._cell = {"value": a.get("data-value"), "class": a.get("class"), "text": ""}
            self._row.append(self._cell)
        elif tag == "th" and a.get("scope") == "col":
            self.tables[-1]["columns"].append("")
            self._cell = "col"
        elif tag == "img":
            self.images.append({**a, "section": self._section})
        elif tag == "rect" and "height" in a and not a.get("fill", "url").startswith("url"):
            self.bars.append(a)

    def handle_endtag(self, tag):
        if tag == "tr":
            self._row = None
        if tag in ("td", "th"):
            self._cell = None
        if tag == "details":
            self._details = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell == "col":
            self.tables[-1]["columns"][-1] += data
        elif isinstance(self._cell, dict):
            self._cell["text"] += data


def checker(size: int, square: int, a, b) -> np.ndarray:
    """(size, size, 3) uint8 checkerboard of colours a and b in squares of ``square`` px."""
    yy, xx = np.mgrid[:size, :size] // square
    return np.where(((yy + xx) % 2 == 0)[..., None], np.array(a, np.uint8), np.array(b, np.uint8))


def solid(h: int, w: int, colour) -> np.ndarray:
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = colour
    return img


HEADLINE = {
    "columns": ["thesis", "improved", "none", "oracle"],
    "rows": [
        {"label": "wrinkle angular error", "unit": "deg", "better": "lower",
         "values": {"thesis": 6.2, "improved": 4.1, "none": 9.5, "oracle": 1.3},
         "metric": "ndm_uv.{m}.wrinkle.angular_error_deg.median"},
        {"label": "skin angular error", "unit": "deg", "better": "lower",
         "values": {"thesis": 2.0, "improved": None, "none": 2.4, "oracle": 1.9}},
        {"label": "relit colour error", "unit": "ΔE", "better": "lower",
         "values": {"thesis": 3.0, "improved": 3.5, "none": 2.5, "oracle": 1.0}},
        {"label": "wrinkle detail captured", "unit": "fraction", "better": "higher",
         "values": {"thesis": 0.24, "improved": 0.655, "none": 0.0, "oracle": 1.0}},
    ],
    "sentences": ["thesis: wrinkle error 6.2 deg against 9.5 without details (24 % of the possible).",
                  "improved: wrinkle error 4.1 deg against 9.5 without details (66 % of the possible)."],
    "notes": ["oracle: the true normal map on the reconstructed mesh; pixels: wrinkle mask <x>."],
}


def sample_report():
    """A small two-method report built from metric functions on synthetic normals, with a
    headline and a row of crops in distinctive colours (cyan, an orange / blue checkerboard)."""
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
    swatch = solid(24, 32, MAGENTA)
    gray = np.linspace(0, 1, 24 * 32).reshape(24, 32)
    crop_maps = {m: (e[8:24, 8:24], k[8:24, 8:24]) for m, (e, k) in maps.items()}
    return {"title": "Report <script>alert(1)</script> & co",
            "metrics": flatten(nested), "methods": ["thesis", "improved"],
            "metadata": {"seed": 3, "dataset_hash": "sha256:<x>", "versions": {"numpy": "2"}},
            "better": {"*.median": "lower"},
            "headline": HEADLINE,
            "crops": {"Forehead wrinkles": {"truth": checker(CROP, 8, ORANGE, BLUE),
                                            "none": solid(CROP, CROP, (128, 128, 128)),
                                            "thesis": solid(CROP, CROP, CYAN),
                                            "improved": np.full((CROP, CROP, 3), 0.25),
                                            "oracle": checker(CROP, 8, ORANGE, BLUE)}},
            "crop_heatmaps": {"Forehead error": {"vmax": 15.0, "unit": "degrees", "maps": crop_maps}},
            "heatmaps": {"Angular error": {"vmax": 15.0, "unit": "degrees", "maps": maps}},
            "images": {"Renders": {"truth": swatch, "gray float": gray}},
            "plots": [{"title": "By region", "kind": "bar", "categories": ["skin", "lip", "brow"],
                       "series": {"thesis": [1.0, 2.0, 4.0], "improved": [0.5, None, 3.0],
                                  "none": [2.0, 2.5, 5.0], "oracle": [0.2, 0.3, 1.0]},
                       "ylabel": "deg"},
                      {"title": "By expression", "kind": "line", "categories": ["a", "b"],
                       "series": {"thesis": [1.0, 2.0]}}],
            "tables": {"Timings": {"columns": ["stage", "s"], "rows": [["sfs <fast>", 1.5]]}}}


def old_style_report():
    """The page dict as run.py wrote it before the headline and crops existed."""
    rep = sample_report()
    for key in ("headline", "crops", "crop_heatmaps"):
        del rep[key]
    return rep


def parse(text: str) -> PageParser:
    p = PageParser()
    p.feed(text)
    p.close()
    return p


def decode(img: dict) -> np.ndarray:
    """RGB pixels of a parsed <img> holding a PNG data URI."""
    assert img["src"].startswith("data:image/png;base64,")
    buf = np.frombuffer(base64.b64decode(img["src"].split(",", 1)[1]), np.uint8)
    return cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def images_of(page: PageParser, section: str) -> list[dict]:
    return [i for i in page.images if i["section"] == section]


def headline_table(page: PageParser) -> dict:
    (table,) = [t for t in page.tables if t["class"] == "headline"]
    return table


def assert_tables_hold_every_metric(rep: dict, page: PageParser) -> None:
    """Every metric of ``rep`` is in a metric table, exactly (data-value) and as shown."""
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


def test_tables_hold_every_metric_with_the_right_numbers():
    rep = sample_report()
    assert_tables_hold_every_metric(rep, parse(render_report_html(rep)))


def test_best_method_is_marked_where_the_direction_is_known():
    rep = sample_report()
    page = parse(render_report_html(rep))
    normals = next(t for t in page.tables if t["group"] == "normals" and t["kind"] == "methods")
    median = normals["rows"]["normals.skin.angular_error_deg.median"]
    assert [c["class"] for c in median] == [None, "best"]            # improved has lower error
    assert all(c["class"] is None for c in normals["rows"]["normals.skin.angular_error_deg.p90"])


def test_page_order_headline_first_then_crops_then_the_rest():
    text = render_report_html(sample_report())
    page = parse(text)
    order = ["headline", "crops", "plots", "heatmaps", "images", "metrics", "tables", "metadata"]
    assert page.sections == order
    assert re.findall(r'<nav>(.*?)</nav>', text)[0].count("<a ") == len(order)
    assert re.findall(r'href="#(\w+)"', text) == order
    assert headline_table(page)["section"] == "headline"             # the first table of the page
    assert page.tables[0] is headline_table(page)


def test_headline_columns_best_values_and_captured_percentages():
    page = parse(render_report_html(sample_report()))
    table = headline_table(page)
    assert table["columns"] == ["", "thesis", "improved", "none", "oracle"]
    rows = table["rows"]
    assert list(rows) == [r["label"] for r in HEADLINE["rows"]]

    def best(label):
        return [col for col, c in zip(table["columns"][1:], rows[label])
                if "best" in (c["class"] or "").split()]

    # the oracle (1.3, 1.9, 1.0) is lower than every competitor in these rows, and never marked
    assert best("wrinkle angular error") == ["improved"]
    assert best("skin angular error") == ["thesis"]                  # improved has no value
    assert best("relit colour error") == ["none"]                    # no details can win
    assert best("wrinkle detail captured") == ["improved"]           # higher is better
    skin = [c["text"] for c in rows["skin angular error"]]
    assert skin == ["2", "—", "2.4", "1.9"]
    assert [c["text"] for c in rows["wrinkle detail captured"]] == ["24 %", "66 %", "—", "—"]
    assert [float(c["value"]) for c in rows["wrinkle angular error"]] == [6.2, 4.1, 9.5, 1.3]
    refs = [c["class"].split() for c in rows["wrinkle angular error"][2:]]
    assert refs == [["ref", "ref-first"], ["ref"]]                   # none / oracle set apart
    text = "".join(page.text)
    assert all(sentence in text for sentence in HEADLINE["sentences"] + HEADLINE["notes"])


def test_headline_puts_the_references_last_and_shows_the_metric_as_tooltip():
    headline = {**HEADLINE, "columns": ["none", "thesis", "oracle", "improved"]}
    text = render_report_html({"metrics": {}, "headline": headline})
    assert headline_table(parse(text))["columns"] == ["", "thesis", "improved", "none", "oracle"]
    assert 'title="ndm_uv.{m}.wrinkle.angular_error_deg.median"' in text
    with pytest.raises(InputError, match="headline"):
        render_report_html({"metrics": {}, "headline": {"rows": []}})


def test_crops_are_one_row_of_equal_tiles_with_their_pixels():
    rep = sample_report()
    page = parse(render_report_html(rep))
    crops = images_of(page, "crops")
    tiles = rep["crops"]["Forehead wrinkles"]
    heat = rep["crop_heatmaps"]["Forehead error"]
    assert [i["alt"] for i in crops] == list(tiles) + list(heat["maps"])
    for img, expected in zip(crops, tiles.values()):
        expected = np.round(expected * 255).astype(np.uint8) if expected.dtype != np.uint8 else expected
        np.testing.assert_array_equal(decode(img), expected)
    # five 64 px tiles: enlarged 3x (192 px, the largest whole factor for which five fit 1184 px)
    assert {(i["width"], i["height"]) for i in crops[:5]} == {("192", "192")}
    assert all(i.get("class") != "smooth" for i in crops)            # pixelated, not smoothed
    err, mask = heat["maps"]["thesis"]
    np.testing.assert_array_equal(decode(crops[5]), heatmap(err, mask, 15.0))
    ids = re.findall(r'\bid="([^"]+)"', render_report_html(rep))
    assert len(ids) == len(set(ids))                                 # colour-bar gradients too


def test_crops_are_never_scaled_down_and_share_the_widest_tile_size():
    wide = {"a": np.zeros((200, 200, 3), np.uint8), "b": np.zeros((200, 300, 3), np.uint8),
            "c": np.zeros((100, 100, 3), np.uint8)}
    page = parse(render_report_html({"metrics": {}, "crops": {"big": wide}}))
    shown = [(int(i["width"]), int(i["height"])) for i in images_of(page, "crops")]
    assert shown == [(300, 300), (300, 200), (300, 300)]             # all as wide as the widest
    small = {"a": np.zeros((100, 100, 3), np.uint8)}
    page = parse(render_report_html({"metrics": {}, "crops": {"one": small}}))
    assert images_of(page, "crops")[0]["width"] == "200"             # 2x, not past 256 px


def test_images_are_embedded_png_data_uris_with_the_given_pixels():
    rep = sample_report()
    page = parse(render_report_html(rep))
    heat, imgs = images_of(page, "heatmaps"), images_of(page, "images")
    assert (len(heat), len(imgs)) == (2, 2)
    err, mask = rep["heatmaps"]["Angular error"]["maps"]["thesis"]
    np.testing.assert_array_equal(decode(heat[0]), heatmap(err, mask, 15.0))
    np.testing.assert_array_equal(decode(imgs[0]), rep["images"]["Renders"]["truth"])
    gray = rep["images"]["Renders"]["gray float"]
    np.testing.assert_array_equal(decode(imgs[1])[..., 1], np.round(gray * 255).astype(np.uint8))
    assert int(imgs[0]["width"]) >= 192                              # small images scaled up


def test_bar_heights_are_proportional_to_the_values():
    page = parse(render_report_html(sample_report()))
    thesis = [float(b["height"]) for b in page.bars if b["fill"] == "#0072B2"
              and float(b["width"]) > 12]                            # bars, not the legend swatch
    assert len(thesis) == 3
    assert thesis[1] / thesis[0] == pytest.approx(2.0, rel=0.02)
    assert thesis[2] / thesis[0] == pytest.approx(4.0, rel=0.02)
    improved = [b for b in page.bars if b["fill"] == "#E69F00" and float(b["width"]) > 12]
    assert len(improved) == 2                                        # None draws no bar
    none = [b for b in page.bars if b["fill"] == NONE_COLOUR]
    oracle = [b for b in page.bars if b.get("stroke") == ORACLE_COLOUR]
    assert len(none) == len(oracle) == 4                             # 3 bars and a legend swatch


def test_bar_plots_with_many_categories_are_drawn_horizontally():
    def kinds(plots):
        return re.findall(r'<svg class="chart (\w+)"', render_report_html({"metrics": {},
                                                                            "plots": plots}))

    def bar(n, **extra):
        return {"title": "t", "kind": "bar", "categories": [f"c{i}" for i in range(n)],
                "series": {"thesis": [1.0] * n}, **extra}

    assert kinds([bar(8), bar(9), bar(34), bar(3, kind="hbar")]) == ["bar", "hbar", "hbar", "hbar"]


def test_metric_tables_are_collapsed_by_group_under_a_search_box():
    rep = sample_report()
    text = render_report_html(rep)
    page = parse(text)
    metric_tables = [t for t in page.tables if t["kind"] is not None]
    assert len(metric_tables) == 3                                   # markers, normals, shared
    for table in metric_tables:
        assert table["section"] == "metrics"
        assert table["details"] is not None and "open" not in table["details"]
        assert table["details"]["data-group"] == table["group"]
    summaries = [re.sub(r"<[^>]+>", "", m) for m in re.findall(r"<summary>(.*?)</summary>", text)]
    counts = {t["group"] + (" (shared)" if t["kind"] == "shared" else ""): len(t["rows"])
              for t in metric_tables}
    assert summaries == [f"{g} · {n} row{'s' if n != 1 else ''}" for g, n in counts.items()]
    assert '<input type="search" id="metric-search"' in text
    (script,) = re.findall(r"<script>(.*?)</script>", text, re.S)
    assert "metric-search" in script and "location.hash" in script and "data-metric" in script


def test_text_is_escaped_and_page_is_self_contained_and_deterministic(tmp_path):
    rep = sample_report()
    text = render_report_html(rep)
    page = parse(text)
    assert page.tags.count("script") == 1                            # ours; the title's is text
    assert "Report <script>alert(1)</script> & co" in "".join(page.text)
    assert "sfs <fast>" in "".join(page.text) and "sha256:<x>" in "".join(page.text)
    assert "sha256:&lt;x&gt;" in text and "oracle: the true normal map" in text
    assert not re.search(r'(src|href)="(?!data:|#)', text)           # nothing fetched from outside
    assert not re.search(r"<script[^>]*\ssrc=|<link\b|@import|url\((?!#)", text)
    namespace_free = text.replace('xmlns="http://www.w3.org/2000/svg"', "")
    assert "http:" not in namespace_free and "https:" not in namespace_free
    write_report_html(tmp_path / "r" / "report.html", rep)
    write_report_html(tmp_path / "again.html", rep)
    assert (tmp_path / "r" / "report.html").read_bytes() == (tmp_path / "again.html").read_bytes()
    assert (tmp_path / "r" / "report.html").read_text(encoding="utf-8") == text


def test_an_old_style_page_without_headline_or_crops_still_renders():
    rep = old_style_report()
    page = parse(render_report_html(rep))
    assert page.sections == ["plots", "heatmaps", "images", "metrics", "tables", "metadata"]
    assert not [t for t in page.tables if t["class"] == "headline"]
    assert_tables_hold_every_metric(rep, page)
    assert len(images_of(page, "heatmaps")) == 2 and not images_of(page, "crops")
    minimal = parse(render_report_html({"metrics": {"a.b": 1.0}}))
    assert minimal.sections == ["metrics"] and minimal.tables[0]["rows"] == {
        "a.b": [{"value": "1.0", "class": None, "text": "1"}]}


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
    with pytest.raises(InputError, match="plots\\[0\\].kind: expected 'bar', 'hbar' or 'line'"):
        render_report_html({"metrics": {}, "plots": [{"kind": "pie"}]})
    with pytest.raises(InputError, match="a.b: expected a finite"):
        render_report_html({"metrics": {"a.b": float("nan")}})
