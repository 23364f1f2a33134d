"""The report's SVG charts: labels never overlap, bars are to scale, none / oracle stand apart."""

import math
import xml.etree.ElementTree as ET

import pytest

from validation.report.report_svg import (
    CHAR_PX,
    NONE_COLOUR,
    ORACLE_COLOUR,
    ORACLE_FILL,
    PALETTE,
    bar_chart_svg,
    hbar_chart_svg,
    line_chart_svg,
    series_colours,
    x_label_layout,
)

EXPRESSIONS = [f"expression_{i:02d}" + "_smile" * (i % 3) for i in range(34)]


def elements(svg: str, tag: str, cls: str | None = None) -> list[ET.Element]:
    """The ``tag`` elements of a chart (parsed as XML: it must be well formed), by class."""
    root = ET.fromstring(svg)
    found = [e for e in root.iter() if e.tag.rsplit("}", 1)[-1] == tag]
    return [e for e in found if cls is None or cls in e.get("class", "").split()]


def bars(svg: str, **paint) -> list[ET.Element]:
    """The value bars with this paint (fill=..., stroke=...), legend swatches left out."""
    return [r for r in elements(svg, "rect") if float(r.get("y")) > 50
            and all(r.get(k) == v for k, v in paint.items())]


def tick_positions(svg: str, coordinate: str) -> dict[float, float]:
    """{tick value: position along ``coordinate``} of the value-axis tick labels."""
    return {float(t.text): float(t.get(coordinate)) for t in elements(svg, "text", "tick")}


def hbar34() -> tuple[str, dict]:
    series = {"thesis": [1.0 + 0.25 * i for i in range(34)], "improved": [2.0] * 34,
              "none": [9.0] * 34, "oracle": [0.5] * 34}
    return hbar_chart_svg("NDM error over wrinkles by expression", EXPRESSIONS, series, "deg"), series


def test_hbar_has_one_label_per_category_far_enough_apart():
    svg, _ = hbar34()
    labels = elements(svg, "text", "cat")
    assert [t.text for t in labels] == EXPRESSIONS
    ys = sorted(float(t.get("y")) for t in labels)
    assert min(b - a for a, b in zip(ys, ys[1:])) >= 11
    # the labels sit left of the plot, right-aligned, and fit the margin
    left = min(float(r.get("x")) for r in bars(svg))
    widest = max(CHAR_PX * len(c) for c in EXPRESSIONS)
    assert all(t.get("text-anchor") == "end" and float(t.get("x")) < left for t in labels)
    assert all(float(t.get("x")) - widest >= 0 for t in labels)
    # every bar is nearer its own category's label than any other label
    label_y = [float(t.get("y")) for t in labels]
    for paint in ({"fill": PALETTE[0]}, {"fill": NONE_COLOUR}, {"stroke": ORACLE_COLOUR}):
        rects = bars(svg, **paint)
        assert len(rects) == 34
        for i, r in enumerate(rects):
            centre = float(r.get("y")) + float(r.get("height")) / 2
            assert min(range(34), key=lambda k: abs(label_y[k] - centre)) == i


def test_hbar_height_grows_with_the_categories():
    def height(n):
        svg = hbar_chart_svg("t", EXPRESSIONS[:n], {"a": [1.0] * n, "b": [2.0] * n})
        return float(ET.fromstring(svg).get("height"))

    h10, h20, h34 = height(10), height(20), height(34)
    assert h34 - h20 == pytest.approx((h20 - h10) * 14 / 10)          # the same px per category
    assert h34 > 34 * 11


def test_hbar_widths_are_proportional_to_the_values_on_the_axis_scale():
    svg, series = hbar34()
    ticks = tick_positions(svg, "x")
    assert 0.0 in ticks and max(ticks) >= 9.0                          # the axis covers the data
    top = max(ticks)
    px_per_unit = (ticks[top] - ticks[0.0]) / top
    thesis = bars(svg, fill=PALETTE[0])
    for bar, v in zip(thesis, series["thesis"]):
        assert float(bar.get("x")) == pytest.approx(ticks[0.0], abs=0.06)   # from zero
        assert float(bar.get("width")) == pytest.approx(v * px_per_unit, abs=0.1)
    w = [float(b.get("width")) for b in thesis]
    assert w[33] / w[0] == pytest.approx(series["thesis"][33] / series["thesis"][0], rel=0.01)


def test_hbar_negative_values_extend_left_of_zero():
    svg = hbar_chart_svg("t", ["a", "b"], {"m": [-2.0, 4.0]})
    ticks = tick_positions(svg, "x")
    neg, pos = bars(svg, fill=PALETTE[0])
    assert float(neg.get("x")) + float(neg.get("width")) == pytest.approx(ticks[0.0], abs=0.1)
    assert float(pos.get("width")) == pytest.approx(2 * float(neg.get("width")), abs=0.1)


def test_none_and_oracle_have_their_documented_colours_and_legend():
    svg, _ = hbar34()
    none = bars(svg, fill=NONE_COLOUR)
    oracle = bars(svg, fill=ORACLE_FILL, stroke=ORACLE_COLOUR)
    assert len(none) == len(oracle) == 34
    assert len(bars(svg, fill=PALETTE[1])) == 34                       # improved: second colour
    legend = {t.text: t for t in elements(svg, "text", "legend")}
    assert list(legend) == ["thesis", "improved", "none", "oracle"]
    swatches = [r for r in elements(svg, "rect") if float(r.get("y")) < 50]
    assert [(s.get("fill"), s.get("stroke")) for s in swatches] == [
        (PALETTE[0], None), (PALETTE[1], None), (NONE_COLOUR, None), (ORACLE_FILL, ORACLE_COLOUR)]
    # the references take no palette colour: a method keeps its colour with or without them
    assert series_colours(["none", "a", "oracle", "b"]) == {
        "none": NONE_COLOUR, "a": PALETTE[0], "oracle": ORACLE_COLOUR, "b": PALETTE[1]}


def test_vertical_bars_keep_short_labels_level_and_apart():
    cats = ["skin", "lip", "brow", "cheek"]
    svg = bar_chart_svg("t", cats, {"m": [1.0, 2.0, 3.0, 4.0], "none": [2.0] * 4})
    labels = elements(svg, "text", "cat")
    assert [t.text for t in labels] == cats and not any(t.get("transform") for t in labels)
    xs = [float(t.get("x")) for t in labels]
    for (a, ca), (b, cb) in zip(zip(xs, cats), zip(xs[1:], cats[1:])):
        assert b - a >= CHAR_PX * (len(ca) + len(cb)) / 2             # estimated extents apart
    assert float(ET.fromstring(svg).get("height")) == 320
    assert len(bars(svg, fill=NONE_COLOUR)) == 4


def test_vertical_bars_turn_long_labels_and_grow_to_hold_them():
    cats = [f"a long category label {i}" for i in range(6)]
    svg = bar_chart_svg("t", cats, {"m": [1.0] * 6})
    labels = elements(svg, "text", "cat")
    assert [t.text for t in labels] == cats
    assert all(t.get("transform", "").startswith("rotate(-45 ") for t in labels)
    slot = float(labels[1].get("x")) - float(labels[0].get("x"))
    assert slot * math.sin(math.radians(45)) >= 11                    # turned lines stay apart
    height = float(ET.fromstring(svg).get("height"))
    assert height >= 320 - 48 + CHAR_PX * len(cats[0]) * math.sin(math.radians(45))


def test_many_labels_on_a_line_chart_are_turned_upright_and_thinned_when_needed():
    angle, step, _ = x_label_layout(EXPRESSIONS, 520 / 34)
    assert (angle, step) == (90, 1)                                   # 15.3 px apart: all fit
    angle, step, _ = x_label_layout([f"c{i:03d}" for i in range(100)], 5.2)
    assert angle == 90 and step == 3                                  # every 3rd: 15.6 px apart
    svg = line_chart_svg("t", EXPRESSIONS, {"m": [1.0] * 34, "oracle": [0.5] * 34})
    xs = sorted(float(t.get("x")) for t in elements(svg, "text", "cat"))
    assert len(xs) == 34 and min(b - a for a, b in zip(xs, xs[1:])) >= 11
    (oracle_line,) = [p for p in elements(svg, "polyline") if p.get("stroke") == ORACLE_COLOUR]
    assert oracle_line.get("stroke-dasharray")                        # dashed: the bound


def test_long_category_labels_are_cut_with_the_full_name_as_tooltip():
    name = "x" * 80
    svg = hbar_chart_svg("t", [name, "b"], {"m": [1.0, 2.0]})
    label = elements(svg, "text", "cat")[0]
    assert label.text.endswith("…") and len(label.text) < len(name)
    assert label.find("{http://www.w3.org/2000/svg}title").text == name


def test_mismatched_series_length_is_an_error():
    with pytest.raises(ValueError, match="2 values for 3 categories"):
        hbar_chart_svg("t", ["a", "b", "c"], {"m": [1.0, 2.0]})
