"""What a sweep writes for people and programs: one table (CSV and JSON lines), one SVG plot of
each headline metric against each varied parameter, and an HTML page holding them.

Table: one row per sweep point and method. Columns: ``point`` (index), one column per varied
parameter (its path, the value as varied), ``method``, ``status`` ("ok" or "failed"), the
headline metrics (``HEADLINE``: the report's metric names with the method segment taken out),
``seconds`` (reconstruction and scoring), ``error`` (empty when ok), ``capture_key`` and
``task_key`` (see validation/studies/sweep_plan.py). A failed row has empty metric cells (``null`` in
JSON).

Plots: x is the parameter (numbers on a linear axis; words and vectors as evenly spaced
categories), y the metric; a dot per row, coloured by method, and for parameters with at most
``MAX_LINE_LEVELS`` distinct values a line through the mean over the other parameters at each
value (the parameter's main effect). Same data, same bytes.
"""

from __future__ import annotations

import csv
import html
import io
import json
import math
from pathlib import Path

from facedetail.formats.atomic import write_text
from validation.report.report_html import _CSS
from validation.report.report_svg import PALETTE, nice_ticks, tick_label

#: (table column, metric name in the flat metrics; {m} is the method)
HEADLINE = (
    ("markers.triangulation_error_mm.rms", "markers.triangulation_error_mm.rms"),
    ("geometry.coarse_to_true_mm.mean", "geometry.coarse_to_true_mm.mean"),
    ("normals.skin.angular_error_deg.median", "normals.{m}.skin.angular_error_deg.median"),
    ("ndm_uv.wrinkle.angular_error_deg.median", "ndm_uv.{m}.wrinkle.angular_error_deg.median"),
    ("ndm_uv.skin.angular_error_deg.median", "ndm_uv.{m}.skin.angular_error_deg.median"),
)
MAX_LINE_LEVELS = 12

_W, _H = 520, 300
_CSS_EXTRA = "#table thead th{max-width:11em;vertical-align:bottom}"
_L, _R, _T, _B = 64, 16, 52, 52


def columns(parameters) -> list[str]:
    return (["point", *parameters, "method", "status", *(c for c, _ in HEADLINE), "seconds",
             "error", "capture_key", "task_key"])


def table_rows(plan, records: dict) -> list[dict]:
    """Rows (dicts in ``columns`` order) of every point × method; records: tkey -> result."""
    rows = []
    for p in plan.points:
        for m in plan.methods:
            tkey = plan.task_key(p, m)
            rec = records[tkey]
            ok = rec.get("status") == "ok"
            metrics = rec.get("metrics", {}) if ok else {}
            row = {"point": p.index, **p.values, "method": m,
                   "status": "ok" if ok else "failed"}
            for col, name in HEADLINE:
                v = metrics.get(name.format(m=m))
                row[col] = float(v) if v is not None and math.isfinite(v) else None
            row.update(seconds=round(rec["seconds"], 3) if ok else None,
                       error="" if ok else rec.get("error", "not run"),
                       capture_key=p.capture_key, task_key=tkey)
            rows.append(row)
    return rows


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, list):
        return json.dumps(v)
    if isinstance(v, float):
        return repr(v)
    return str(v)


def table_csv(rows: list[dict], cols: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    return buf.getvalue()


def table_jsonl(rows: list[dict], cols: list[str]) -> str:
    return "".join(json.dumps({c: r.get(c) for c in cols}, allow_nan=False) + "\n" for r in rows)


# --------------------------------------------------------------------------------------------
# Plots


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _f(x: float) -> str:
    return f"{x:.1f}"


def _label(v) -> str:
    return v if isinstance(v, str) else json.dumps(v)


def _x_axis(values: list, numeric: bool, levels) -> tuple[list[float], list[tuple], tuple]:
    """x coordinates of ``values``, the (x, label) ticks and the x range shown. Numbers: ticks
    at the values themselves when there are few (a grid), else round ticks; 5 % margins."""
    if numeric:
        xs = [float(v) for v in values]
        lo, hi = min(xs), max(xs)
        distinct = sorted(set(xs))
        if len(distinct) <= MAX_LINE_LEVELS:
            ticks = [(x, tick_label(float(f"{x:.6g}"))) for x in distinct]
        else:
            ticks = [(t, tick_label(t)) for t in nice_ticks(lo, hi, 5)
                     if lo - 1e-9 * (hi - lo) <= t <= hi + 1e-9 * (hi - lo)]
        pad = 0.05 * (hi - lo) if hi > lo else 1.0
        return xs, ticks, (lo - pad, hi + pad)
    labels = [_label(v) for v in levels] if levels else sorted({_label(v) for v in values})
    index = {k: i for i, k in enumerate(labels)}
    return ([float(index[_label(v)]) for v in values], [(float(i), k) for k, i in index.items()],
            (-0.5, len(labels) - 0.5))


def metric_plot_svg(title: str, rows: list[dict], parameter: str, metric: str, methods,
                    numeric: bool, levels=(), ylabel: str = "") -> str:
    """One metric against one parameter (see the module docstring); rows : table rows."""
    parts = [f'<svg class="chart" xmlns="http://www.w3.org/2000/svg" width="{_W}" height="{_H}" '
             f'viewBox="0 0 {_W} {_H}" role="img" aria-label="{_e(title)}">',
             f'<text class="title" x="{_L}" y="20">{_e(title)}</text>']
    done = [r for r in rows if r.get(metric) is not None]
    if not done:
        parts.append(f'<text x="{_W // 2}" y="{_H // 2}" text-anchor="middle">no finished '
                     'points</text></svg>')
        return "".join(parts)
    xs, xticks, (xlo, xhi) = _x_axis([r[parameter] for r in done], numeric, levels)
    ys = [float(r[metric]) for r in done]
    yt = nice_ticks(min(0.0, min(ys)), max(ys), 5)
    ylo, yhi = yt[0], max(yt[-1], max(ys))
    pw, ph = _W - _L - _R, _H - _T - _B

    def X(x):
        return _L + (x - xlo) / (xhi - xlo) * pw

    def Y(y):
        return _T + ph - (y - ylo) / (yhi - ylo) * ph

    for t in yt:
        parts.append(f'<line class="grid" x1="{_L}" y1="{_f(Y(t))}" x2="{_W - _R}" '
                     f'y2="{_f(Y(t))}"/><text class="tick" x="{_L - 6}" y="{_f(Y(t))}" '
                     f'dy="0.32em" text-anchor="end">{_e(tick_label(t))}</text>')
    for x, label in xticks:
        parts.append(f'<text class="cat" x="{_f(X(x))}" y="{_H - _B + 16}" '
                     f'text-anchor="middle">{_e(label)}</text>')
    parts.append(f'<line class="axis" x1="{_L}" y1="{_T}" x2="{_L}" y2="{_T + ph}"/>'
                 f'<line class="axis" x1="{_L}" y1="{_T + ph}" x2="{_W - _R}" y2="{_T + ph}"/>'
                 f'<text class="axis" x="{_L + pw / 2:.1f}" y="{_H - 10}" '
                 f'text-anchor="middle">{_e(parameter)}</text>'
                 f'<text class="axis" transform="translate(14 {_T + ph / 2:.1f}) rotate(-90)" '
                 f'text-anchor="middle">{_e(ylabel)}</text>')
    draw_means = len(set(xs)) <= MAX_LINE_LEVELS
    legend_x = _L
    for j, m in enumerate(methods):
        colour = PALETTE[j % len(PALETTE)]
        mine = [(x, y, r[parameter]) for x, y, r in zip(xs, ys, done) if r["method"] == m]
        if draw_means and mine:
            at: dict[float, list[float]] = {}
            for x, y, _ in mine:
                at.setdefault(x, []).append(y)
            line = " ".join(f"{_f(X(x))},{_f(Y(sum(v) / len(v)))}" for x, v in sorted(at.items()))
            parts.append(f'<polyline fill="none" stroke="{colour}" stroke-width="2" '
                         f'points="{line}"/>')
        for x, y, v in mine:
            parts.append(f'<circle cx="{_f(X(x))}" cy="{_f(Y(y))}" r="3.5" fill="{colour}" '
                         f'fill-opacity="0.7"><title>{_e(m)}: {_e(parameter)} = '
                         f'{_e(_label(v))}, {y:.4g}</title></circle>')
        parts.append(f'<rect x="{legend_x}" y="30" width="12" height="12" fill="{colour}"/>'
                     f'<text class="legend" x="{legend_x + 16}" y="40">{_e(m)}</text>')
        legend_x += 28 + 7 * len(m)
    return "".join(parts) + "</svg>"


def _unit(metric: str) -> str:
    return "deg" if "_deg" in metric else "mm" if "_mm" in metric else ""


def plots(plan, rows: list[dict]) -> dict[str, str]:
    """{file name: SVG} for every headline metric × varied parameter."""
    out = {}
    for ax in plan.axes:
        for col, _ in HEADLINE:
            name = f"{col}__{ax.path}.svg".replace("/", "_")
            levels = ax.levels if not ax.numeric else ()
            out[name] = metric_plot_svg(col, rows, ax.path, col, plan.methods,
                                        ax.numeric, levels, _unit(col))
    return out


# --------------------------------------------------------------------------------------------
# Page


def _html_cell(v) -> str:
    if v is None:
        return '<td class="missing">–</td>'
    if isinstance(v, float):
        return f'<td data-value="{v!r}">{v:.4g}</td>'
    if isinstance(v, int) and not isinstance(v, bool):
        return f"<td>{v}</td>"
    return f'<td class="text">{_e(_cell(v))}</td>'


def sweep_html(plan, rows: list[dict], cols: list[str], counts: dict, cluster: dict,
               svgs: dict[str, str]) -> str:
    shown = [c for c in cols if c not in ("capture_key", "task_key", "error")]
    breakable = {c: _e(c).replace(".", ".<wbr>").replace("_", "_<wbr>") for c in shown}
    head = "".join(f'<th scope="col">{breakable[c]}</th>' for c in shown)
    body = "".join("<tr>" + "".join(_html_cell(r.get(c)) for c in shown) + "</tr>" for r in rows)
    failed = [r for r in rows if r["status"] != "ok"]
    fails = "".join(f"<li>point {r['point']} ({_e(r['method'])}): {_e(r['error'])}</li>"
                    for r in failed)
    by_metric = "".join(
        f'<h3>{_e(col)}</h3><div class="grid">'
        + "".join(svg for name, svg in svgs.items() if name.startswith(f"{col}__")) + "</div>"
        for col, _ in HEADLINE)
    summary = ", ".join(f"{k} {v}" for k, v in counts.items())
    workers = {k: v for k, v in cluster.items() if k != "threads"}
    defn = "".join(f"<li><code>--vary {_e(a.spec)}</code></li>" for a in plan.axes)
    mode = "grid" if plan.opts.samples is None else \
        f"{plan.opts.samples} random samples (seed {plan.opts.sample_seed})"
    title = f"facedetail sweep — preset {plan.opts.preset}, seed {plan.opts.seed}"
    return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f'<title>{_e(title)}</title><style>{_CSS}{_CSS_EXTRA}</style></head><body><main>'
            f'<header><h1>{_e(title)}</h1><p class="sub">{_e(mode)} · methods: '
            f'{_e(", ".join(plan.methods))} · {_e(summary)}</p>'
            '<nav><a href="#table">Table</a><a href="#plots">Plots</a>'
            '<a href="#definition">Definition</a><a href="table.csv">table.csv</a>'
            '<a href="table.jsonl">table.jsonl</a></nav></header>'
            f'<section id="table"><h2>Table</h2><table><thead><tr>{head}</tr></thead>'
            f'<tbody>{body}</tbody></table>'
            + (f'<h3>Failed tasks</h3><ul>{fails}</ul>' if failed else "")
            + f'</section><section id="plots"><h2>Plots</h2>{by_metric}</section>'
            f'<section id="definition"><h2>Definition</h2><ul>{defn}</ul>'
            f'<p class="note">{_e(json.dumps(workers, sort_keys=True))}</p></section>'
            '</main></body></html>\n')


def write_sweep_report(plan, rows: list[dict], counts: dict, cluster: dict) -> dict:
    """Write table.csv, table.jsonl, plots/*.svg and report.html under the sweep's folder;
    returns {kind: path}."""
    out = Path(plan.out)
    cols = columns([a.path for a in plan.axes])
    svgs = plots(plan, rows)
    files = {"csv": out / "table.csv", "jsonl": out / "table.jsonl",
             "html": out / "report.html", "plots": out / "plots"}
    write_text(files["csv"], table_csv(rows, cols))
    write_text(files["jsonl"], table_jsonl(rows, cols))
    for name, svg in svgs.items():
        write_text(files["plots"] / name, svg + "\n")
    write_text(files["html"], sweep_html(plan, rows, cols, counts, cluster, svgs))
    return files


__all__ = ["HEADLINE", "columns", "table_rows", "table_csv", "table_jsonl", "metric_plot_svg",
           "plots", "sweep_html", "write_sweep_report"]
