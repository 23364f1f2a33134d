"""The human-readable report: one self-contained HTML file (inline CSS, PNG data URIs, inline SVG).

``report`` dict given to ``write_report_html`` (only "metrics" is required)::

    title    : str
    metrics  : {dotted name: number}            # the flat map of report.json
    methods  : [method name, ...]               # table columns, in this order
    metadata : dict                             # shown as a key/value table
    better   : {glob pattern: "lower" | "higher"}   # optional: bold the best method per row
    heatmaps : {section: {"vmax": float, "unit": str,
                          "maps": {caption: (err (H, W), mask (H, W) bool or None)}}}
    images   : {section: (H, W, 3) image | {caption: (H, W, 3) image}}   # e.g. truth / with /
                                                                         # without details
    plots    : [{"title": str, "kind": "bar" | "line", "categories": [...],
                 "series": {name: [value or None per category]}, "ylabel": str}]
    tables   : {title: {"columns": [...], "rows": [[cell, ...], ...]}}

A metric belongs to a method when one of its dotted segments is that method's name: the first
such segment is taken out to give the row name (``normals.thesis.skin.median`` and
``thesis.normals.skin.median`` both give row ``normals.skin.median``, column ``thesis``).
Other metrics are shown in "shared" tables with one value column. Tables are grouped by the
row name's first segment, with sub-headings for the rest of the path. Images: uint8 as is,
float clipped to [0, 1] (encode linear renders with facedetail.images.linear_to_srgb first).
"""

from __future__ import annotations

import base64
import fnmatch
import html
import json
import math
import os
import re
from typing import Mapping, Sequence

import cv2
import numpy as np

from facedetail.atomic import write_text
from facedetail.errors import InputError

from .report_json import flatten
from .report_svg import bar_chart_svg, colorbar_svg, line_chart_svg

#: Colour of pixels outside the mask in heat maps (not part of the colour map).
NOT_SCORED_RGB = (214, 214, 214)

#: Viridis (perceptually uniform, readable in grey and with colour-vision deficiencies), RGB.
VIRIDIS = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_VIRIDIS)[:, 0, ::-1]

_LEAF_ORDER = ("mean", "median", "rms", "p90", "max")
_MIN_TILE_PX, _MAX_TILE_PX = 192, 360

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
figure{margin:0;background:#fff;padding:6px;box-shadow:0 1px 2px rgba(0,0,0,.08)}
figcaption{font-size:12px;color:#444;text-align:center;margin-top:4px;max-width:360px}
img{display:block;image-rendering:pixelated}img.smooth{image-rendering:auto}
svg{background:#fff;box-shadow:0 1px 2px rgba(0,0,0,.08);font-size:11px}
svg text{fill:#333}svg .title{font-size:14px;font-weight:600}svg .grid{stroke:#e3e6eb}
svg .axis{stroke:#555;fill:#333}svg .legend{font-size:12px}
.colorbar{box-shadow:none;background:none;margin-top:4px}.note{color:#666;font-size:12px}
.kv td,td.text{text-align:left;font-family:inherit}.kv th{padding-left:10px}
"""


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


def _figure(img, caption: str, field: str) -> str:
    a = _to_uint8(img, field)
    h, w = a.shape[:2]
    scale = max(1, math.ceil(_MIN_TILE_PX / w)) if w < _MIN_TILE_PX else min(1.0, _MAX_TILE_PX / w)
    dw, dh = round(w * scale), round(h * scale)
    smooth = ' class="smooth"' if scale < 1 else ""      # pixelated only when enlarged
    return (f'<figure><img{smooth} src="{png_data_uri(a)}" width="{dw}" height="{dh}" '
            f'alt="{_e(caption)}">'
            f'<figcaption>{_e(caption)}</figcaption></figure>')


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


def _better(name: str, better: Mapping[str, str]) -> str | None:
    for pattern, direction in better.items():
        if fnmatch.fnmatchcase(name, pattern):
            return direction
    return None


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
            out.append(_one_table(top, kind, groups[top], rows, columns, better))
    return '<div class="tables">' + "".join(out) + "</div>"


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
        direction = _better(row, better)
        present = [values[c] for c in columns if c in values]
        best = (min(present) if direction == "lower" else max(present)) \
            if direction in ("lower", "higher") and len(present) > 1 else None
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
            f'<caption>{_e(top)}{" (shared)" if kind == "shared" else ""}</caption>'
            f'<thead><tr><th scope="col">metric</th>{head}</tr></thead>'
            f'<tbody>{"".join(body)}</tbody></table>')


def _heatmap_sections(heatmaps: Mapping) -> str:
    out = []
    for k, (section, spec) in enumerate(heatmaps.items()):
        try:
            vmax, unit, maps = float(spec["vmax"]), str(spec.get("unit", "")), spec["maps"]
        except (KeyError, TypeError, ValueError):
            raise InputError(None, f"heatmaps.{section}", "expected {'vmax': number, 'unit': str, "
                                                          "'maps': {caption: (err, mask)}}") from None
        figs = "".join(_figure(heatmap(err, mask, vmax), caption, f"heatmaps.{section}.{caption}")
                       for caption, (err, mask) in maps.items())
        out.append(f'<h3>{_e(section)}</h3><div class="grid">{figs}</div>'
                   f'{colorbar_svg(VIRIDIS, vmax, unit, gradient_id=f"colorbar{k}")}'
                   f'<p class="note">Grey: not scored (outside the mask). One scale for every map '
                   f'of this row.</p>')
    return "".join(out)


def _image_sections(images: Mapping) -> str:
    out = []
    for section, content in images.items():
        tiles = content.items() if isinstance(content, Mapping) else [(section, content)]
        figs = "".join(_figure(img, caption, f"images.{section}.{caption}") for caption, img in tiles)
        out.append(f'<h3>{_e(section)}</h3><div class="grid">{figs}</div>')
    return "".join(out)


def _plot_sections(plots: Sequence[Mapping]) -> str:
    out = []
    for i, p in enumerate(plots):
        kind = p.get("kind", "bar")
        draw = {"bar": bar_chart_svg, "line": line_chart_svg}.get(kind)
        if draw is None:
            raise InputError(None, f"plots[{i}].kind", f"expected 'bar' or 'line', got {kind!r}")
        try:
            out.append(draw(p.get("title", ""), p["categories"], p["series"], p.get("ylabel", "")))
        except (KeyError, ValueError, TypeError) as err:
            raise InputError(None, f"plots[{i}]", f"bad plot data: {err}") from None
    return '<div class="grid">' + "".join(out) + "</div>"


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


def render_report_html(report: Mapping) -> str:
    """The report page as a string (see the module docstring for ``report``)."""
    if not isinstance(report, Mapping) or "metrics" not in report:
        raise InputError(None, "report", "expected a dict with at least 'metrics'")
    metrics = flatten(dict(report["metrics"]))
    methods = [str(m) for m in report.get("methods", [])]
    title = str(report.get("title", "Facial-detail validation report"))
    sections = [("metrics", "Metrics", _metric_tables(metrics, methods, report.get("better", {})))]
    for key, heading, render in (("heatmaps", "Error maps", _heatmap_sections),
                                 ("images", "Images", _image_sections),
                                 ("plots", "Plots", _plot_sections),
                                 ("tables", "Tables", _extra_tables)):
        if report.get(key):
            sections.append((key, heading, render(report[key])))
    meta = report.get("metadata") or {}
    if meta:
        sections.append(("metadata", "Metadata",
                         f'<table class="kv"><tbody>{"".join(_kv_rows(meta))}</tbody></table>'))
    nav = "".join(f'<a href="#{k}">{_e(h)}</a>' for k, h, _ in sections)
    body = "".join(f'<section id="{k}"><h2>{_e(h)}</h2>{content}</section>'
                   for k, h, content in sections)
    sub = f"Methods: {', '.join(methods)}" if methods else "No methods named"
    return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{_e(title)}</title><style>{_CSS}</style></head>"
            f'<body><main><header><h1>{_e(title)}</h1><p class="sub">{_e(sub)} · '
            f'{len(metrics)} metrics</p><nav>{nav}</nav></header>{body}</main></body></html>\n')


def write_report_html(path: str | os.PathLike, report: Mapping) -> None:
    """Write the report page atomically: one self-contained HTML file (no external resources)."""
    write_text(path, render_report_html(report))
