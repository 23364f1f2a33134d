"""Inline SVG for the HTML report: grouped bar charts (vertical for a few categories, horizontal
for many), line charts and a colour-bar legend.

Hand-written SVG (no plotting library): every text is escaped, every number is written with a
fixed precision, so the same data give the same bytes.

Labels never overlap: text is 11 px (the report's CSS) and its width is estimated as
``CHAR_PX`` per character. Below a vertical chart the category labels stay level when they fit
their slot, are turned 45° (or 90°) when they do not, and only every k-th is written when even
turned labels would sit closer than ``MIN_LABEL_GAP_PX``. ``hbar_chart_svg`` writes one row per
category, labels on the left, and grows in height with the number of categories.

Two series names are references, not methods, and are drawn apart from the method colours
(``PALETTE``, in series order): ``"none"`` (no details) as a solid mid-grey ``NONE_COLOUR`` bar
or line, ``"oracle"`` (the bound) as a white bar outlined in dark grey ``ORACLE_COLOUR`` or a
dashed dark-grey line. The legend shows them the same way.
"""

from __future__ import annotations

import html
import math
from typing import Mapping, Sequence

import numpy as np

#: Okabe–Ito colours, distinguishable with the common colour-vision deficiencies.
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000")
#: The "none" series (no details): a solid mid-grey bar / line.
NONE_COLOUR = "#999999"
#: The "oracle" series (the bound): a white bar outlined in this dark grey / a dashed line.
ORACLE_COLOUR = "#333333"
ORACLE_FILL = "#ffffff"

#: Estimated width of one character of 11 px text, and the least distance between two labels.
CHAR_PX, MIN_LABEL_GAP_PX = 6.5, 12.0

_W, _H = 600, 320                        # chart size in px (taller when labels are turned)
_LEFT, _RIGHT, _TOP, _BOTTOM = 64, 16, 56, 48
_MAX_LABEL_CHARS = 36                    # longer category labels are cut, with a tooltip
_HBAR_BAR_PX, _HBAR_GAP_PX = 7, 8        # horizontal bars: one bar's thickness, gap per group
_HBAR_MAX_LEFT = 12 + CHAR_PX * _MAX_LABEL_CHARS
_SIN45 = math.sqrt(0.5)


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _f(x: float) -> str:
    return f"{x:.1f}"


def nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """About ``n`` round tick values (steps of 1, 2 or 5 × 10^k) covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"nice_ticks: non-finite range {lo}..{hi}")
    if hi <= lo:
        hi = lo + (abs(lo) if lo else 1.0)
    raw = (hi - lo) / max(n, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    first = math.floor(lo / step + 1e-9) * step
    count = int(math.ceil((hi - first) / step - 1e-9)) + 1
    return [round(first + i * step, 12) for i in range(count)]


def tick_label(v: float) -> str:
    """Short label of a tick value (no trailing zeros, -0 shown as 0)."""
    return f"{v:.6g}" if v != 0 else "0"


def label_px(text: str) -> float:
    """Estimated width in px of ``text`` at 11 px."""
    return CHAR_PX * len(text)


def series_colours(names: Sequence[str]) -> dict[str, str]:
    """{series name: colour}: "none" and "oracle" their own greys, the others ``PALETTE`` in
    order (the references take no palette colour, so a method keeps its colour with or
    without them)."""
    colours, k = {}, 0
    for name in names:
        if name in ("none", "oracle"):
            colours[name] = NONE_COLOUR if name == "none" else ORACLE_COLOUR
        else:
            colours[name] = PALETTE[k % len(PALETTE)]
            k += 1
    return colours


def _bar_paint(name: str, colour: str) -> str:
    """SVG paint attributes of a bar (or legend swatch) of series ``name``."""
    if name == "oracle":
        return f'fill="{ORACLE_FILL}" stroke="{colour}" stroke-width="1.5"'
    return f'fill="{colour}"'


def _short(label: str) -> str:
    return label if len(label) <= _MAX_LABEL_CHARS else label[:_MAX_LABEL_CHARS - 1] + "…"


def colorbar_svg(lut: np.ndarray, vmax: float, unit: str, gradient_id: str,
                 width: int = 320) -> str:
    """Horizontal colour bar from 0 to ``vmax`` with ticks; lut : (256, 3) uint8 RGB.

    gradient_id : an id unique within the page (SVG gradients are referenced by id).
    """
    h, bar_h, pad = 52, 14, 12
    stops = "".join(f'<stop offset="{i / 16:.4f}" stop-color="#{r:02x}{g:02x}{b:02x}"/>'
                    for i, (r, g, b) in enumerate(lut[np.linspace(0, 255, 17).astype(int)]))
    ticks = [t for t in nice_ticks(0.0, vmax, 4) if t <= vmax * (1 + 1e-9)]
    span = width - 2 * pad
    marks = "".join(
        f'<line x1="{_f(pad + span * t / vmax)}" y1="{bar_h + 2}" x2="{_f(pad + span * t / vmax)}" '
        f'y2="{bar_h + 6}" stroke="#333"/><text x="{_f(pad + span * t / vmax)}" y="{bar_h + 18}" '
        f'text-anchor="middle">{_e(tick_label(t))}</text>' for t in ticks)
    return (f'<svg class="colorbar" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{h}" '
            f'viewBox="0 0 {width} {h}" role="img" '
            f'aria-label="colour scale 0 to {_e(tick_label(vmax))} {_e(unit)}">'
            f'<defs><linearGradient id="{_e(gradient_id)}">{stops}'
            f'</linearGradient></defs>'
            f'<rect x="{pad}" y="1" width="{span}" height="{bar_h}" '
            f'fill="url(#{_e(gradient_id)})" stroke="#555"/>{marks}'
            f'<text x="{width - pad}" y="{h - 2}" text-anchor="end" class="unit">{_e(unit)} '
            f'(≥ {_e(tick_label(vmax))} shown as {_e(tick_label(vmax))})</text></svg>')


def _svg_open(kind: str, title: str, height: float) -> list[str]:
    return [f'<svg class="chart {kind}" xmlns="http://www.w3.org/2000/svg" width="{_W}" '
            f'height="{_f(height)}" viewBox="0 0 {_W} {_f(height)}" role="img" '
            f'aria-label="{_e(title)}">',
            f'<text class="title" x="{_LEFT}" y="20">{_e(title)}</text>']


def _value_axis(lo: float, hi: float, length: float) -> tuple[list[float], float, float]:
    """(ticks, lo, px per unit) of a value axis ``length`` px long covering [lo, hi]."""
    ticks = nice_ticks(lo, hi, 5)
    lo, hi = min(lo, ticks[0]), max(hi, ticks[-1])
    return ticks, lo, length / (hi - lo)


def _frame(kind: str, title: str, ylabel: str, lo: float, hi: float,
           bottom: float = _BOTTOM) -> tuple[list[str], float, float]:
    """SVG opening, title, y grid and axis of a vertical chart with ``bottom`` px below the plot
    area; returns (parts, y0, scale) with y = y0 - v * scale."""
    plot_h = _H - _TOP - _BOTTOM
    ticks, lo, scale = _value_axis(lo, hi, plot_h)
    y0 = _TOP + plot_h + lo * scale
    parts = _svg_open(kind, title, _TOP + plot_h + bottom)
    for t in ticks:
        y = _f(y0 - t * scale)
        parts.append(f'<line class="grid" x1="{_LEFT}" y1="{y}" x2="{_W - _RIGHT}" y2="{y}"/>'
                     f'<text class="tick" x="{_LEFT - 6}" y="{y}" dy="0.32em" '
                     f'text-anchor="end">{_e(tick_label(t))}</text>')
    parts.append(f'<text class="axis" transform="translate(14 {_TOP + plot_h / 2:.1f}) rotate(-90)" '
                 f'text-anchor="middle">{_e(ylabel)}</text>')
    parts.append(f'<line class="axis" x1="{_LEFT}" y1="{_TOP}" x2="{_LEFT}" y2="{_TOP + plot_h}"/>')
    return parts, y0, scale


def _legend(colours: Mapping[str, str]) -> str:
    x, items = _LEFT, []
    for name, colour in colours.items():
        items.append(f'<rect x="{x}" y="32" width="12" height="12" {_bar_paint(name, colour)}/>'
                     f'<text class="legend" x="{x + 16}" y="42">{_e(name)}</text>')
        x += 28 + 7 * len(str(name))
    return "".join(items)


def _check(categories: Sequence, series: Mapping[str, Sequence]) -> tuple[list[str], dict]:
    cats = [str(c) for c in categories]
    clean = {}
    for name, values in series.items():
        if len(values) != len(cats):
            raise ValueError(f"plot series {name!r}: {len(values)} values for {len(cats)} categories")
        clean[str(name)] = [None if v is None or not math.isfinite(float(v)) else float(v)
                            for v in values]
    return cats, clean


def _range(series: dict) -> tuple[float, float]:
    vals = [v for vs in series.values() for v in vs if v is not None]
    return (min(0.0, min(vals)), max(0.0, max(vals))) if vals else (0.0, 1.0)


def x_label_layout(cats: Sequence[str], slot: float) -> tuple[int, int, float]:
    """How category labels ``slot`` px apart fit under a chart: (angle in degrees, 0 / 45 / 90;
    step, every step-th label is written; px needed below the plot area)."""
    widest = max((label_px(_short(c)) for c in cats), default=0.0)
    if widest <= slot - 4:
        return 0, 1, _BOTTOM
    angle = 45 if slot * _SIN45 >= MIN_LABEL_GAP_PX else 90
    spacing = slot * (_SIN45 if angle == 45 else 1.0)
    step = max(1, math.ceil(MIN_LABEL_GAP_PX / spacing - 1e-9))
    return angle, step, 22 + widest * (_SIN45 if angle == 45 else 1.0)


def _x_labels(cats: list[str], centres: list[float], layout: tuple[int, int, float]) -> str:
    angle, step, _ = layout
    base = _H - _BOTTOM
    out = []
    for i in range(0, len(cats), step):
        c, x = cats[i], centres[i]
        text = _e(_short(c)) + (f"<title>{_e(c)}</title>" if _short(c) != c else "")
        if angle == 0:
            out.append(f'<text class="cat" x="{_f(x)}" y="{base + 18}" text-anchor="middle">'
                       f'{text}</text>')
            continue
        out.append(f'<text class="cat" x="{_f(x)}" y="{base + 10}" dy="0.35em" text-anchor="end" '
                   f'transform="rotate(-{angle} {_f(x)} {base + 10})">{text}</text>')
    return "".join(out)


def _slot(cats: Sequence) -> float:
    return (_W - _LEFT - _RIGHT) / max(len(cats), 1)


def bar_chart_svg(title: str, categories: Sequence, series: Mapping[str, Sequence[float | None]],
                  ylabel: str = "") -> str:
    """Grouped vertical bars: one group per category (e.g. region), one bar per series (e.g.
    method). For a few categories; ``hbar_chart_svg`` reads better with many.

    series : {name: values, one per category; None = no value (no bar)}.
    """
    cats, ser = _check(categories, series)
    colours = series_colours(list(ser))
    slot = _slot(cats)
    layout = x_label_layout(cats, slot)
    parts, y0, scale = _frame("bar", title, ylabel, *_range(ser), bottom=layout[2])
    bar = slot * 0.8 / max(len(ser), 1)
    for j, (name, values) in enumerate(ser.items()):
        for i, v in enumerate(values):
            if v is None:
                continue
            x = _LEFT + i * slot + slot * 0.1 + j * bar
            top, bottom = sorted((y0 - v * scale, y0))
            parts.append(f'<rect x="{_f(x)}" y="{_f(top)}" width="{_f(bar * 0.92)}" '
                         f'height="{_f(bottom - top)}" {_bar_paint(name, colours[name])}>'
                         f'<title>{_e(name)} / {_e(cats[i])}: {v:.4g}</title></rect>')
    parts.append(f'<line class="axis" x1="{_LEFT}" y1="{_f(y0)}" x2="{_W - _RIGHT}" y2="{_f(y0)}"/>')
    parts.append(_x_labels(cats, [_LEFT + (i + 0.5) * slot for i in range(len(cats))], layout))
    parts.append(_legend(colours))
    return "".join(parts) + "</svg>"


def hbar_chart_svg(title: str, categories: Sequence, series: Mapping[str, Sequence[float | None]],
                   xlabel: str = "") -> str:
    """Grouped horizontal bars: one row group per category (labels on the left, one bar per
    series), value axis along x with ticks above and below; the height grows with the number
    of categories, so any number of labels stays legible.

    series : {name: values, one per category; None = no value (no bar)}.
    """
    cats, ser = _check(categories, series)
    colours = series_colours(list(ser))
    labels = [_short(c) for c in cats]
    left = min(_HBAR_MAX_LEFT, max(_LEFT, 12 + max((label_px(c) for c in labels), default=0)))
    group = max(MIN_LABEL_GAP_PX + 4, len(ser) * _HBAR_BAR_PX + _HBAR_GAP_PX)
    top = _TOP + 18                                   # room for the upper tick labels
    bottom_y = top + group * len(cats)
    ticks, lo, scale = _value_axis(*_range(ser), _W - _RIGHT - left)
    x0 = left - lo * scale
    parts = _svg_open("hbar", title, bottom_y + 44)
    for t in ticks:
        x = _f(x0 + t * scale)
        parts.append(f'<line class="grid" x1="{x}" y1="{top}" x2="{x}" y2="{_f(bottom_y)}"/>'
                     + "".join(f'<text class="tick" x="{x}" y="{_f(y)}" text-anchor="middle">'
                               f'{_e(tick_label(t))}</text>' for y in (top - 6, bottom_y + 14)))
    for i, (cat, label) in enumerate(zip(cats, labels)):
        tip = f"<title>{_e(cat)}</title>" if label != cat else ""
        parts.append(f'<text class="cat" x="{_f(left - 6)}" y="{_f(top + (i + 0.5) * group)}" '
                     f'dy="0.32em" text-anchor="end">{_e(label)}{tip}</text>')
    for j, (name, values) in enumerate(ser.items()):
        for i, v in enumerate(values):
            if v is None:
                continue
            x_a, x_b = sorted((x0, x0 + v * scale))
            y = top + i * group + _HBAR_GAP_PX / 2 + j * _HBAR_BAR_PX
            parts.append(f'<rect x="{_f(x_a)}" y="{_f(y)}" width="{_f(x_b - x_a)}" '
                         f'height="{_f(_HBAR_BAR_PX - 1)}" {_bar_paint(name, colours[name])}>'
                         f'<title>{_e(name)} / {_e(cats[i])}: {v:.4g}</title></rect>')
    parts.append(f'<line class="axis" x1="{_f(x0)}" y1="{top}" x2="{_f(x0)}" y2="{_f(bottom_y)}"/>')
    parts.append(f'<text class="axis" x="{_f((left + _W - _RIGHT) / 2)}" y="{_f(bottom_y + 34)}" '
                 f'text-anchor="middle">{_e(xlabel)}</text>')
    parts.append(_legend(colours))
    return "".join(parts) + "</svg>"


def line_chart_svg(title: str, categories: Sequence, series: Mapping[str, Sequence[float | None]],
                   ylabel: str = "") -> str:
    """One line with dots per series over ordered categories (e.g. expressions); None = gap."""
    cats, ser = _check(categories, series)
    colours = series_colours(list(ser))
    slot = _slot(cats)
    layout = x_label_layout(cats, slot)
    parts, y0, scale = _frame("line", title, ylabel, *_range(ser), bottom=layout[2])
    xs = [_LEFT + (i + 0.5) * slot for i in range(len(cats))]
    for name, values in ser.items():
        colour = colours[name]
        dash = ' stroke-dasharray="5 3"' if name == "oracle" else ""
        run: list[str] = []
        for x, v in zip(xs + [None], values + [None]):
            if v is None:
                if len(run) > 1:
                    parts.append(f'<polyline fill="none" stroke="{colour}" stroke-width="2"{dash} '
                                 f'points="{" ".join(run)}"/>')
                run = []
                continue
            run.append(f"{_f(x)},{_f(y0 - v * scale)}")
        for i, v in enumerate(values):
            if v is not None:
                parts.append(f'<circle cx="{_f(xs[i])}" cy="{_f(y0 - v * scale)}" r="3.5" '
                             f'fill="{colour}"><title>{_e(name)} / {_e(cats[i])}: {v:.4g}</title>'
                             f'</circle>')
    parts.append(_x_labels(cats, xs, layout))
    parts.append(_legend(colours))
    return "".join(parts) + "</svg>"
