"""The human-readable report: one self-contained HTML file (inline CSS and script, PNG data URIs,
inline SVG; nothing is fetched from elsewhere).

``report`` dict given to ``write_report_html`` (only "metrics" is required; every other key is
optional and its section is left out when absent)::

    title    : str
    headline : {"columns": [method, ..., "none", "oracle"],
                "rows": [{"label": str, "unit": str, "better": "lower" | "higher",
                          "values": {column: number or None},
                          "metric": str}],          # optional: the metric name pattern, a tooltip
                "sentences": [str, ...],            # one per method, what the numbers say
                "notes": [str, ...]}                # small print: what each oracle holds fixed, ...
    crops    : {section: {caption: (H, W, 3) image}}    # a picture row: truth / none / methods /
                                                        # oracle, same size, full resolution
    crop_heatmaps : like heatmaps, shown under the crops
    metrics  : {dotted name: number}            # the flat map of report.json
    methods  : [method name, ...]               # table columns, in this order
    metadata : dict                             # shown as a key/value table
    better   : {glob pattern: "lower" | "higher"}   # optional: bold the best method per row
    heatmaps : {section: {"vmax": float, "unit": str,
                          "maps": {caption: (err (H, W), mask (H, W) bool or None)}}}
    images   : {section: (H, W, 3) image | {caption: (H, W, 3) image}}   # e.g. truth / with /
                                                                         # without details
    plots    : [{"title": str, "kind": "bar" | "hbar" | "line", "categories": [...],
                 "series": {name: [value or None per category]}, "ylabel": str}]
    tables   : {title: {"columns": [...], "rows": [[cell, ...], ...]}}

Page order: title, headline, crops (then crop_heatmaps), plots, error maps (heatmaps), images,
metric tables, extra tables, metadata; the navigation links to each section present.

Headline: a small table, methods as columns in the given order, then ``none`` (and
``none_stereo`` where it was scored) and ``oracle`` (set apart: lighter italic header, a rule
before them). In each row the best value among the methods and the no-detail columns is
bold; the oracle is a bound, not a competitor, and is never marked. A missing value is an em
dash. A row whose label contains "captured" (the fraction of the possible improvement a method
captures) is shown in per cent, with no value for none / oracle.
Below it the sentences as a list and the notes in small print.

Crops: one row of equal-size tiles per section, never scaled down; small tiles are enlarged by
a whole factor (pixelated) towards ``CROP_PX`` as far as the row still fits the page width
(a row too wide at full resolution scrolls sideways rather than wrap).

Plots: a bar plot with more than ``VERTICAL_BAR_MAX_CATEGORIES`` categories (or "kind":
"hbar") is drawn with horizontal bars, one row per category, so no label overlaps another; the
series "none" (solid mid grey) and "oracle" (white, outlined in dark grey) stand apart from the
methods' colours (see validation/report/report_svg.py).

Metric tables: a metric belongs to a method when one of its dotted segments is that method's
name: the first such segment is taken out to give the row name (``normals.thesis.skin.median``
and ``thesis.normals.skin.median`` both give row ``normals.skin.median``, column ``thesis``).
Other metrics are shown in "shared" tables with one value column. Tables are grouped by the
row name's first segment, with sub-headings for the rest of the path; each group is a
collapsed ``<details>`` naming the group and its row count. A search box above them keeps the
rows whose name contains every word typed (case-insensitive), opens the groups holding a
match and hides the others; clearing it collapses them again. A link can open the report
filtered: ``report.html#search=wrinkle%20median`` fills the box with "wrinkle median" on load
(and whenever the hash changes).

Images: uint8 as is, float clipped to [0, 1] (encode linear renders with
facedetail.formats.images.linear_to_srgb first).
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import re
from typing import Mapping, Sequence

import cv2
import numpy as np

from facedetail.errors import InputError
from facedetail.formats.atomic import write_text
from validation.report.regression import direction
from validation.report.report_json import flatten
from validation.report.report_svg import bar_chart_svg, colorbar_svg, hbar_chart_svg, line_chart_svg

#: Colour of pixels outside the mask in heat maps (not part of the colour map).
NOT_SCORED_RGB = (214, 214, 214)

#: Viridis (perceptually uniform, readable in grey and with colour-vision deficiencies), RGB.
VIRIDIS = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_VIRIDIS)[:, 0, ::-1]

#: A bar plot with more categories than this is drawn with horizontal bars.
VERTICAL_BAR_MAX_CATEGORIES = 8
#: Crops narrower than this are enlarged by a whole factor towards it (never beyond).
CROP_PX = 256
#: Headline columns that are references, not methods, in the order they close the table
#: (none_stereo: the stereo head without detail, in a run with stereo methods).
REFERENCE_COLUMNS = ("none", "none_stereo", "oracle")

_LEAF_ORDER = ("mean", "median", "rms", "p90", "max")
_MIN_TILE_PX, _MAX_TILE_PX = 192, 360
_ROW_PX, _GAP_PX, _FIGURE_PAD_PX = 1184, 12, 12    # page content width, figure gap and padding

_CSS = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",sans-serif;color:#1d1d1f;
background:#f6f7f9;margin:0}
main{max-width:1240px;margin:0 auto;padding:20px 28px 48px}
h1{font-size:24px;margin:8px 0 2px}h2{font-size:19px;margin:30px 0 10px;border-bottom:2px solid #d8dce3;
padding-bottom:4px}h3{font-size:15px;margin:18px 0 6px;color:#333}
.sub{color:#555;margin:0 0 8px}nav a{margin-right:14px;color:#0b5cad;text-decoration:none}
.tables{display:flex;flex-wrap:wrap;gap:18px;align-items:flex-start}
table{border-collapse:collapse;background:#fff;box-shadow:0 1px 2px rgba(0,0,0,.08);font-size:13px}
caption{text-align:left;font-weight:600;padding:6px 2px;font-size:14px}
th,td{padding:3px 10px;border-bottom:1px solid #eceef2}
thead th{background:#2f3b4c;color:#fff;font-weight:600;text-align:right}
thead th:first-child{text-align:left}
tbody th{text-align:left;font-weight:normal;padding-left:22px}
td{text-align:right;font-variant-numeric:tabular-nums;
font-family:ui-monospace,"DejaVu Sans Mono",monospace}
tr.group th{background:#eef1f5;font-weight:600;padding-left:10px;color:#2f3b4c}
td.best{font-weight:700;color:#0a5c36}td.missing{color:#aaa}
.grid{display:flex;flex-wrap:wrap;gap:12px;align-items:flex-end}
.grid.crops{flex-wrap:nowrap;overflow-x:auto;padding-bottom:2px}.grid.plots{align-items:flex-start}
figure{margin:0;background:#fff;padding:6px;box-shadow:0 1px 2px rgba(0,0,0,.08)}
figcaption{font-size:12px;color:#444;text-align:center;margin-top:4px;max-width:360px}
img{display:block;image-rendering:pixelated}img.smooth{image-rendering:auto}
svg{background:#fff;box-shadow:0 1px 2px rgba(0,0,0,.08);font-size:11px}
svg text{fill:#333}svg .title{font-size:14px;font-weight:600}svg .grid{stroke:#e3e6eb}
svg .axis{stroke:#555;fill:#333}svg .legend{font-size:12px}
.colorbar{box-shadow:none;background:none;margin-top:4px}.note{color:#666;font-size:12px}
.kv td,td.text{text-align:left;font-family:inherit}.kv th{padding-left:10px}
[hidden]{display:none!important}
table.headline{font-size:14px}table.headline td{padding:5px 14px}
table.headline tbody th{padding-left:10px}.unit{color:#777;font-size:12px}
table.headline thead th.ref{background:#8792a2;font-style:italic;font-weight:normal}
table.headline td.ref{background:#f7f8fa;color:#555;font-style:italic}
table.headline td.best{color:#0a5c36}
table.headline .ref-first{border-left:2px solid #b3bac5}
ul.sentences{margin:10px 0 4px;padding-left:20px}ul.notes{margin:4px 0;padding-left:20px;
color:#666;font-size:12px}
.groups details{margin:6px 0}.groups summary{cursor:pointer;font-weight:600;padding:3px 0}
.groups table{margin:4px 0 10px}.count{color:#777;font-weight:normal}
#metric-search{font:inherit;padding:5px 8px;width:min(440px,100%);box-sizing:border-box}
"""

#: Filters the metric rows by the words in #metric-search; fills it from "#search=..." on load.
_SEARCH_JS = """(function(){
var box=document.getElementById("metric-search"),out=document.getElementById("metric-count");
function apply(){
var words=box.value.toLowerCase().split(/\\s+/).filter(Boolean),shown=0,total=0;
document.querySelectorAll("details.metric-group").forEach(function(d){
var hits=0,head=null;
d.querySelectorAll("tbody tr").forEach(function(tr){
if(!tr.hasAttribute("data-metric")){head=tr;tr.hidden=words.length>0;return;}
var name=tr.getAttribute("data-metric").toLowerCase();
var ok=words.every(function(w){return name.indexOf(w)>=0;});
tr.hidden=!ok;total++;
if(ok){hits++;if(head)head.hidden=false;}
});
shown+=hits;d.hidden=hits===0;d.open=words.length>0&&hits>0;
});
out.textContent=words.length?shown+" of "+total+" rows match":"";
}
function fromHash(){
var m=/^#search=(.*)$/.exec(location.hash);
if(m){box.value=decodeURIComponent(m[1].replace(/\\+/g," "));apply();}
}
box.addEventListener("input",apply);window.addEventListener("hashchange",fromHash);fromHash();
})();"""


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def heatmap(err: np.ndarray, mask: np.ndarray | None, vmax: float) -> np.ndarray:
    """Error map -> viridis RGB image: 0 dark blue-violet, ``vmax`` and above yellow.

    err : (H, W) float, finite inside the mask; mask : (H, W) bool or None (all pixels);
    vmax : positive. Pixels outside the mask are light grey ``NOT_SCORED_RGB``.
    Returns (H, W, 3) uint8.
    """
    e = np.asarray(err, np.float64)
    if e.ndim != 2:
        raise InputError(None, "err", f"expected an (H, W) error map, got shape {e.shape}")
    m = np.ones(e.shape, bool) if mask is None else np.asarray(mask)
    if m.dtype != bool or m.shape != e.shape:
        raise InputError(None, "mask", f"expected a bool array of shape {e.shape}, "
                                       f"got {m.dtype} {m.shape}")
    if not (np.isfinite(vmax) and vmax > 0):
        raise InputError(None, "vmax", f"expected a positive number, got {vmax}")
    if not np.isfinite(e[m]).all():
        raise InputError(None, "err", "non-finite errors inside the mask")
    idx = np.round(np.clip(np.where(m, e, 0.0) / vmax, 0.0, 1.0) * 255).astype(np.uint8)
    out = VIRIDIS[idx]
    out[~m] = NOT_SCORED_RGB
    return out


def _to_uint8(img, field: str) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.shape[0] == 0 or a.shape[1] == 0:
        raise InputError(None, field, "expected an (H, W), (H, W, 3) or (H, W, 4) image, "
                                      f"got {a.shape}")
    if a.dtype == np.uint8:
        return a
    if a.dtype == np.uint16:
        return np.round(a / 257.0).astype(np.uint8)
    if a.dtype == bool:
        return a.astype(np.uint8) * 255
    f = a.astype(np.float64)
    if not np.isfinite(f).all():
        raise InputError(None, field, "non-finite pixel values")
    return np.round(np.clip(f, 0.0, 1.0) * 255).astype(np.uint8)


def png_data_uri(img) -> str:
    """PNG data URI of an image ((H, W[, 3|4]) uint8, uint16, bool or float in [0, 1])."""
    a = _to_uint8(img, "image")
    code = cv2.COLOR_RGB2BGR if a.shape[2] == 3 else cv2.COLOR_RGBA2BGRA
    ok, buf = cv2.imencode(".png", cv2.cvtColor(a, code), [cv2.IMWRITE_PNG_COMPRESSION, 6])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def tile_width(w: int) -> int:
    """Shown width of an ordinary figure ``w`` px wide: small ones enlarged by a whole factor
    to at least 192 px, wide ones shrunk to 360 px."""
    if w < _MIN_TILE_PX:
        return w * math.ceil(_MIN_TILE_PX / w)
    return min(w, _MAX_TILE_PX)


def crop_width(w: int, n: int) -> int:
    """Shown width of the ``n`` tiles of a crop row whose widest tile is ``w`` px: never
    smaller, enlarged by a whole factor up to ``CROP_PX`` while the row fits the page width."""
    room = (_ROW_PX - _GAP_PX * (n - 1)) / max(n, 1) - _FIGURE_PAD_PX
    return w * max(1, int(min(CROP_PX, room) // w))


def _figure(a: np.ndarray, caption: str, width: int) -> str:
    """A captioned <img> of the uint8 image ``a`` shown ``width`` px wide (aspect kept)."""
    h, w = a.shape[:2]
    smooth = ' class="smooth"' if width < w else ""       # pixelated unless shrunk
    return (f'<figure><img{smooth} src="{png_data_uri(a)}" width="{width}" '
            f'height="{round(h * width / w)}" alt="{_e(caption)}">'
            f'<figcaption>{_e(caption)}</figcaption></figure>')


def _figure_row(tiles: Sequence[tuple[str, object]], field: str, crop: bool = False) -> str:
    """One row of captioned images; ``crop``: all tiles as wide as the widest, see crop_width."""
    arrays = [(str(c), _to_uint8(img, f"{field}.{c}")) for c, img in tiles]
    if crop:
        shown = crop_width(max((a.shape[1] for _, a in arrays), default=1), len(arrays))
        widths = [shown] * len(arrays)
    else:
        widths = [tile_width(a.shape[1]) for _, a in arrays]
    figs = "".join(_figure(a, c, w) for (c, a), w in zip(arrays, widths))
    return f'<div class="grid{" crops" if crop else ""}">{figs}</div>'


def _fmt(v: float) -> str:
    if float(v).is_integer() and abs(v) < 1e12:
        return str(int(v))
    return f"{v:.4g}"


def _natural(s: str) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


def _leaf_key(leaf: str) -> tuple:
    if leaf in _LEAF_ORDER:
        return (0, _LEAF_ORDER.index(leaf), [])
    return (2 if leaf == "count" else 1, 0, _natural(leaf))


def split_method(name: str, methods: Sequence[str]) -> tuple[str | None, str]:
    """(method, row name): the first dotted segment that is a method is taken out of ``name``."""
    parts = name.split(".")
    for i, p in enumerate(parts):
        if p in methods and len(parts) > 1:
            return p, ".".join(parts[:i] + parts[i + 1:])
    return None, name


def best_value(values: Sequence[float], direction: str | None) -> float | None:
    """The best of ``values`` ("lower" or "higher" is better); None when the direction is
    unknown or there are fewer than two values to compare."""
    if direction not in ("lower", "higher") or len(values) < 2:
        return None
    return min(values) if direction == "lower" else max(values)


def _finite_or_none(v) -> float | None:
    if v is None or isinstance(v, bool):
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _headline_columns(columns: Sequence) -> list[str]:
    """The methods in the given order, then the reference columns present (none, oracle)."""
    cols = [str(c) for c in columns]
    return ([c for c in cols if c not in REFERENCE_COLUMNS]
            + [r for r in REFERENCE_COLUMNS if r in cols])


def _headline_text(v: float, captured: bool) -> str:
    if not captured:
        return _fmt(v)
    pct = 100.0 * v
    return f"{pct:.0f} %" if abs(pct) >= 10 else f"{pct:.2g} %"


def _class_attr(classes: Sequence[str]) -> str:
    return f' class="{" ".join(classes)}"' if classes else ""


def _ref_classes(columns: list[str], i: int) -> list[str]:
    """CSS classes of headline column ``i``: "ref" for none / oracle, "ref-first" on the first
    of them (the rule that sets them apart)."""
    if columns[i] not in REFERENCE_COLUMNS:
        return []
    first = i == 0 or columns[i - 1] not in REFERENCE_COLUMNS
    return ["ref", "ref-first"] if first else ["ref"]


def _headline_row(row: Mapping, columns: list[str]) -> str:
    """One headline row: the best of the methods and none in bold (never the oracle), a
    "captured" row in per cent with nothing for none / oracle, a missing value as an em dash."""
    label = str(row.get("label", ""))
    captured = "captured" in label
    raw = row.get("values") or {}
    values = {c: None if captured and c in REFERENCE_COLUMNS else _finite_or_none(raw.get(c))
              for c in columns}
    rivals = [values[c] for c in columns if c != "oracle" and values[c] is not None]
    best = best_value(rivals, row.get("better"))
    cells = []
    for i, c in enumerate(columns):
        v = values[c]
        classes = _ref_classes(columns, i)
        if v is None:
            classes.append("missing")
        elif best is not None and c != "oracle" and v == best:
            classes.append("best")
        text = "—" if v is None else _e(_headline_text(v, captured))
        value = "" if v is None else f' data-value="{v!r}"'
        cells.append(f'<td{_class_attr(classes)}{value} data-column="{_e(c)}">{text}</td>')
    unit = "" if captured or not row.get("unit") else \
        f' <span class="unit">{_e(row["unit"])}</span>'
    tip = f' title="{_e(row["metric"])}"' if row.get("metric") else ""
    return (f'<tr data-label="{_e(label)}"><th scope="row"{tip}>{_e(label)}{unit}</th>'
            f'{"".join(cells)}</tr>')


def _headline_section(headline: Mapping) -> str:
    """The headline table (methods, then none / oracle) with its sentences and notes."""
    try:
        columns = _headline_columns(headline["columns"])
        rows = "".join(_headline_row(r, columns) for r in headline.get("rows", []))
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise InputError(None, "headline", "expected {'columns': [...], 'rows': [{'label', 'unit', "
                                           f"'better', 'values'}}, ...]}}: {err}") from None
    head = "".join(f'<th scope="col"{_class_attr(_ref_classes(columns, i))}>{_e(c)}</th>'
                   for i, c in enumerate(columns))
    return (f'<table class="headline"><thead><tr><th scope="col"></th>{head}</tr></thead>'
            f'<tbody>{rows}</tbody></table>'
            f'{_text_list("sentences", headline.get("sentences"))}'
            f'{_text_list("notes", headline.get("notes"))}')


def _text_list(cls: str, items) -> str:
    if not items:
        return ""
    return f'<ul class="{cls}">' + "".join(f"<li>{_e(t)}</li>" for t in items) + "</ul>"


def _crop_sections(report: Mapping) -> str:
    """The picture rows (crops), then their error maps (crop_heatmaps)."""
    rows = "".join(f'<h3>{_e(section)}</h3>'
                   f'{_figure_row(list(tiles.items()), f"crops.{section}", crop=True)}'
                   for section, tiles in (report.get("crops") or {}).items())
    return rows + _heatmap_sections(report.get("crop_heatmaps") or {}, "crop_heatmaps", crop=True)


def _metric_tables(metrics: dict[str, float], methods: list[str], better: Mapping[str, str]) -> str:
    per_method: dict[str, dict[str, float]] = {}
    shared: dict[str, dict[str, float]] = {}
    for name, value in metrics.items():
        method, row = split_method(name, methods)
        if method is None:
            shared.setdefault(row, {})["value"] = value
        else:
            per_method.setdefault(row, {})[method] = value
    out = []
    for rows, columns, kind in ((per_method, methods, "methods"), (shared, ["value"], "shared")):
        groups: dict[str, list[str]] = {}
        for row in rows:
            groups.setdefault(row.split(".")[0], []).append(row)
        for top in sorted(groups, key=_natural):
            out.append(_collapsed(top, kind, len(groups[top]),
                                  _one_table(top, kind, groups[top], rows, columns, better)))
    search = ('<p><input type="search" id="metric-search" aria-label="filter metrics by name" '
              'placeholder="filter metrics by name, e.g. wrinkle median"> '
              '<span class="note" id="metric-count"></span></p>')
    return search + '<div class="groups">' + "".join(out) + "</div>"


def _collapsed(top: str, kind: str, count: int, table: str) -> str:
    """A closed <details> holding one group's table, its summary naming the group and row count."""
    name = f"{top} (shared)" if kind == "shared" else top
    rows = f"{count} row{'s' if count != 1 else ''}"
    return (f'<details class="metric-group" data-group="{_e(top)}" data-kind="{kind}">'
            f'<summary>{_e(name)} <span class="count">· {rows}</span></summary>{table}</details>')


def _one_table(top: str, kind: str, names: list[str], rows: dict, columns: list[str],
               better: Mapping[str, str]) -> str:
    def sort_key(row: str):
        parts = row.split(".")
        return ([_natural(p) for p in parts[1:-1]], _leaf_key(parts[-1]))

    head = "".join(f'<th scope="col">{_e(c)}</th>' for c in columns)
    body, parent_seen = [], None
    for row in sorted(names, key=sort_key):
        parts = row.split(".")
        parent, leaf = ".".join(parts[1:-1]), parts[-1]
        if parent != parent_seen:
            if parent:
                body.append(f'<tr class="group"><th colspan="{len(columns) + 1}">'
                            f'{_e(parent.replace(".", " › "))}</th></tr>')
            parent_seen = parent
        values = rows[row]
        best = best_value([values[c] for c in columns if c in values], direction(row, better))
        cells = []
        for c in columns:
            if c not in values:
                cells.append('<td class="missing">—</td>')
                continue
            v = values[c]
            cls = ' class="best"' if best is not None and v == best else ""
            cells.append(f'<td{cls} data-value="{v!r}" title="{v!r}">{_e(_fmt(v))}</td>')
        body.append(f'<tr data-metric="{_e(row)}"><th scope="row">{_e(leaf)}</th>{"".join(cells)}</tr>')
    return (f'<table class="metrics" data-group="{_e(top)}" data-kind="{kind}">'
            f'<thead><tr><th scope="col">metric</th>{head}</tr></thead>'
            f'<tbody>{"".join(body)}</tbody></table>')


def _heatmap_sections(heatmaps: Mapping, field: str = "heatmaps", crop: bool = False) -> str:
    """One row of error maps per section with its colour bar; ``field`` names the report key
    (error messages, colour-bar ids), ``crop``: tiles sized as crops."""
    out = []
    for k, (section, spec) in enumerate(heatmaps.items()):
        try:
            vmax, unit, maps = float(spec["vmax"]), str(spec.get("unit", "")), spec["maps"]
        except (KeyError, TypeError, ValueError):
            raise InputError(None, f"{field}.{section}", "expected {'vmax': number, 'unit': str, "
                                                         "'maps': {caption: (err, mask)}}") from None
        tiles = [(c, heatmap(err, mask, vmax)) for c, (err, mask) in maps.items()]
        out.append(f'<h3>{_e(section)}</h3>{_figure_row(tiles, f"{field}.{section}", crop)}'
                   f'{colorbar_svg(VIRIDIS, vmax, unit, gradient_id=f"{field}-colorbar{k}")}'
                   f'<p class="note">Grey: not scored (outside the mask). One scale for every map '
                   f'of this row.</p>')
    return "".join(out)


def _image_sections(images: Mapping) -> str:
    out = []
    for section, content in images.items():
        tiles = list(content.items()) if isinstance(content, Mapping) else [(section, content)]
        out.append(f'<h3>{_e(section)}</h3>{_figure_row(tiles, f"images.{section}")}')
    return "".join(out)


def _chart_function(plot: Mapping, i: int):
    """The SVG function drawing ``plot``: bars turn horizontal past VERTICAL_BAR_MAX_CATEGORIES."""
    kind = plot.get("kind", "bar")
    if kind == "bar" and len(plot.get("categories", ())) > VERTICAL_BAR_MAX_CATEGORIES:
        kind = "hbar"
    draw = {"bar": bar_chart_svg, "hbar": hbar_chart_svg, "line": line_chart_svg}.get(kind)
    if draw is None:
        raise InputError(None, f"plots[{i}].kind",
                         f"expected 'bar', 'hbar' or 'line', got {kind!r}")
    return draw


def _plot_sections(plots: Sequence[Mapping]) -> str:
    out = []
    for i, p in enumerate(plots):
        draw = _chart_function(p, i)
        axis = p.get("ylabel") or p.get("xlabel") or ""          # the value axis
        try:
            out.append(draw(p.get("title", ""), p["categories"], p["series"], axis))
        except (KeyError, ValueError, TypeError) as err:
            raise InputError(None, f"plots[{i}]", f"bad plot data: {err}") from None
    return '<div class="grid plots">' + "".join(out) + "</div>"


def _cell(v) -> str:
    if isinstance(v, (int, float, np.number)) and not isinstance(v, bool):
        return f'<td data-value="{float(v)!r}">{_e(_fmt(float(v)))}</td>'
    return f'<td class="text">{_e(v)}</td>'


def _extra_tables(tables: Mapping) -> str:
    out = []
    for title, t in tables.items():
        cols = "".join(f'<th scope="col">{_e(c)}</th>' for c in t.get("columns", []))
        rows = "".join("<tr>" + "".join(_cell(v) for v in row) + "</tr>" for row in t.get("rows", []))
        out.append(f'<table class="extra"><caption>{_e(title)}</caption><thead><tr>{cols}</tr></thead>'
                   f'<tbody>{rows}</tbody></table>')
    return '<div class="tables">' + "".join(out) + "</div>"


def _kv_rows(d: Mapping, prefix: str = "") -> list[str]:
    rows = []
    for k in sorted(d, key=str):
        name, v = f"{prefix}{k}", d[k]
        if isinstance(v, Mapping) and v:
            rows += _kv_rows(v, f"{name}.")
        else:
            text = v if isinstance(v, str) else json.dumps(v, sort_keys=True, default=str)
            rows.append(f'<tr><th scope="row">{_e(name)}</th><td>{_e(text)}</td></tr>')
    return rows


def _metadata_table(meta: Mapping) -> str:
    return f'<table class="kv"><tbody>{"".join(_kv_rows(meta))}</tbody></table>'


def page_sections(report: Mapping, metrics: dict[str, float], methods: list[str]) -> list[tuple]:
    """The page's sections in order, as (id, heading, HTML); those without data left out."""
    better = report.get("better", {})
    crops = report.get("crops") or report.get("crop_heatmaps")
    r = report
    return [(key, heading, render()) for key, heading, present, render in (
        ("headline", "Headline", r.get("headline"), lambda: _headline_section(r["headline"])),
        ("crops", "Crops", crops, lambda: _crop_sections(r)),
        ("plots", "Plots", r.get("plots"), lambda: _plot_sections(r["plots"])),
        ("heatmaps", "Error maps", r.get("heatmaps"), lambda: _heatmap_sections(r["heatmaps"])),
        ("images", "Images", r.get("images"), lambda: _image_sections(r["images"])),
        ("metrics", "Metrics", True, lambda: _metric_tables(metrics, methods, better)),
        ("tables", "Tables", r.get("tables"), lambda: _extra_tables(r["tables"])),
        ("metadata", "Metadata", r.get("metadata"), lambda: _metadata_table(r["metadata"])),
    ) if present]


def render_report_html(report: Mapping) -> str:
    """The report page as a string (see the module docstring for ``report``)."""
    if not isinstance(report, Mapping) or "metrics" not in report:
        raise InputError(None, "report", "expected a dict with at least 'metrics'")
    metrics = flatten(dict(report["metrics"]))
    methods = [str(m) for m in report.get("methods", [])]
    title = str(report.get("title", "Facial-detail validation report"))
    sections = page_sections(report, metrics, methods)
    nav = "".join(f'<a href="#{k}">{_e(h)}</a>' for k, h, _ in sections)
    body = "".join(f'<section id="{k}"><h2>{_e(h)}</h2>{content}</section>'
                   for k, h, content in sections)
    sub = f"Methods: {', '.join(methods)}" if methods else "No methods named"
    return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{_e(title)}</title><style>{_CSS}</style></head>"
            f'<body><main><header><h1>{_e(title)}</h1><p class="sub">{_e(sub)} · '
            f'{len(metrics)} metrics</p><nav>{nav}</nav></header>{body}</main>'
            f'<script>{_SEARCH_JS}</script></body></html>\n')


def write_report_html(path: str | os.PathLike, report: Mapping) -> None:
    """Write the report page atomically: one self-contained HTML file (no external resources)."""
    write_text(path, render_report_html(report))
