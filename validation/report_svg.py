"""Inline SVG for the HTML report: grouped bar charts, line charts and a colour-bar legend.

Hand-written SVG (no plotting library): every text is escaped, every number is written with a
fixed precision, so the same data give the same bytes.
"""

from __future__ import annotations

import html
import math
from typing import Mapping, Sequence

import numpy as np

#: Okabe–Ito colours, distinguishable with the common colour-vision deficiencies.
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000")

_W, _H = 600, 320                        # chart size in px
_LEFT, _RIGHT, _TOP, _BOTTOM = 64, 16, 56, 48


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


def _frame(title: str, ylabel: str, lo: float, hi: float) -> tuple[list[str], float, float]:
    """SVG opening, title, y grid and axis; returns (parts, y0, scale) with y = y0 - v * scale."""
    ticks = nice_ticks(lo, hi, 5)
    lo, hi = min(lo, ticks[0]), max(hi, ticks[-1])
    plot_h = _H - _TOP - _BOTTOM
    scale = plot_h / (hi - lo)
    y0 = _TOP + plot_h + lo * scale
    parts = [f'<svg class="chart" xmlns="http://www.w3.org/2000/svg" width="{_W}" height="{_H}" '
             f'viewBox="0 0 {_W} {_H}" role="img" aria-label="{_e(title)}">',
             f'<text class="title" x="{_LEFT}" y="20">{_e(title)}</text>']
    for t in ticks:
        y = _f(y0 - t * scale)
        parts.append(f'<line class="grid" x1="{_LEFT}" y1="{y}" x2="{_W - _RIGHT}" y2="{y}"/>'
                     f'<text class="tick" x="{_LEFT - 6}" y="{y}" dy="0.32em" '
                     f'text-anchor="end">{_e(tick_label(t))}</text>')
    parts.append(f'<text class="axis" transform="translate(14 {_TOP + plot_h / 2:.1f}) rotate(-90)" '
                 f'text-anchor="middle">{_e(ylabel)}</text>')
    parts.append(f'<line class="axis" x1="{_LEFT}" y1="{_TOP}" x2="{_LEFT}" y2="{_TOP + plot_h}"/>')
    return parts, y0, scale


def _legend(names: Sequence[str]) -> str:
    x, items = _LEFT, []
    for i, name in enumerate(names):
        items.append(f'<rect x="{x}" y="32" width="12" height="12" fill="{PALETTE[i % len(PALETTE)]}"/>'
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


def _x_labels(cats: list[str], centres: list[float]) -> str:
    y = _H - _BOTTOM + 18
    return "".join(f'<text class="cat" x="{_f(x)}" y="{y}" text-anchor="middle">{_e(c)}</text>'
                   for c, x in zip(cats, centres))


def bar_chart_svg(title: str, categories: Sequence, series: Mapping[str, Sequence[float | None]],
                  ylabel: str = "") -> str:
    """Grouped bars: one group per category (e.g. region), one bar per series (e.g. method).

    series : {name: values, one per category; None = no value (no bar)}.
    """
    cats, ser = _check(categories, series)
    parts, y0, scale = _frame(title, ylabel, *_range(ser))
    slot = (_W - _LEFT - _RIGHT) / max(len(cats), 1)
    bar = slot * 0.8 / max(len(ser), 1)
    for j, (name, values) in enumerate(ser.items()):
        for i, v in enumerate(values):
            if v is None:
                continue
            x = _LEFT + i * slot + slot * 0.1 + j * bar
            top, bottom = sorted((y0 - v * scale, y0))
            parts.append(f'<rect x="{_f(x)}" y="{_f(top)}" width="{_f(bar * 0.92)}" '
                         f'height="{_f(bottom - top)}" fill="{PALETTE[j % len(PALETTE)]}">'
                         f'<title>{_e(name)} / {_e(cats[i])}: {v:.4g}</title></rect>')
    parts.append(f'<line class="axis" x1="{_LEFT}" y1="{_f(y0)}" x2="{_W - _RIGHT}" y2="{_f(y0)}"/>')
    parts.append(_x_labels(cats, [_LEFT + (i + 0.5) * slot for i in range(len(cats))]))
    parts.append(_legend(list(ser)))
    return "".join(parts) + "</svg>"


def line_chart_svg(title: str, categories: Sequence, series: Mapping[str, Sequence[float | None]],
                   ylabel: str = "") -> str:
    """One line with dots per series over ordered categories (e.g. expressions); None = gap."""
    cats, ser = _check(categories, series)
    parts, y0, scale = _frame(title, ylabel, *_range(ser))
    slot = (_W - _LEFT - _RIGHT) / max(len(cats), 1)
    xs = [_LEFT + (i + 0.5) * slot for i in range(len(cats))]
    for j, (name, values) in enumerate(ser.items()):
        colour = PALETTE[j % len(PALETTE)]
        run: list[str] = []
        for x, v in zip(xs + [None], values + [None]):
            if v is None:
                if len(run) > 1:
                    parts.append(f'<polyline fill="none" stroke="{colour}" stroke-width="2" '
                                 f'points="{" ".join(run)}"/>')
                run = []
                continue
            run.append(f"{_f(x)},{_f(y0 - v * scale)}")
        for i, v in enumerate(values):
            if v is not None:
                parts.append(f'<circle cx="{_f(xs[i])}" cy="{_f(y0 - v * scale)}" r="3.5" '
                             f'fill="{colour}"><title>{_e(name)} / {_e(cats[i])}: {v:.4g}</title>'
                             f'</circle>')
    parts.append(_x_labels(cats, xs))
    parts.append(_legend(list(ser)))
    return "".join(parts) + "</svg>"
