"""The answer first: per method, how its details compare with no detail (``none``) and with
what this pipeline can reach (the ``oracle_normals`` reconstruction), as numbers, a sentence
and a plain-text table.

``detail captured`` = (E_none − E_method) / (E_none − E_oracle) (validation.scoring.comparison),
from the error each row is ranked by: the median angle for NDMs and syntheses, the normalised MSE
for relighting (so that the detail-only oracle, which *is* the reference, has E = 0).
"""

from __future__ import annotations

from facedetail.acquisition.methods import coarse_stage
from validation.scoring.comparison import NONE, ORACLE, detail_captured, none_on

#: What each reference column is, for the report.
NONE_MEANS = ("no detail: an all-zero NDM (UV, image and synthesis scores), the coarse head's "
              "own normals (center-view normals and detail-only relighting), the coarse head "
              "relit without a normal map (whole-result relighting), no warp (alignment); the "
              "coarse head is the first method's (the thesis's RBF on the markers in the "
              "default set) for every method, so a stereo_* method's gain over none includes "
              "its better head; the whole-result relighting also scores none_stereo (the "
              "stereo head relit without a normal map), against which a stereo_* method's "
              "details are judged on its own head")
ORACLE_MEANS = ("oracle_normals: the true center-view normals through the methods' own front "
                "end; it holds fixed the markers, the RBF coarse head and its UV mapping, the "
                "Beier-Neely alignment and the 3.4 filter, so it is the best any shape-from-"
                "shading step can do in this pipeline (in the center view it is the truth). "
                "The stereo_* methods replace that coarse head by their own (fitted to dense "
                "stereo), so where a score depends on the coarse head — the UV mapping, the "
                "whole-result relighting — they can pass the oracle; their head's distance to "
                "the truth is the row 'coarse head to true mesh'")
ATTRIBUTION_MEANS = ("attribution.<method>.<stage>: the method rerun with one input replaced by "
                     "the truth, everything else its own — markers: the true 3D markers; light: "
                     "the capture's calibration (exact in a synthetic capture, so not rerun); "
                     "albedo: the center image divided by the true albedo; coarse_geometry: the "
                     "subject's true wrinkle-free mesh for the RBF head")
COMPOSITION_MEANS = ("the detail map put on each head (facedetail.synthesis.composition): the "
                     "thesis's rows add the NDM (Fig. 13), which holds the expression's coarse "
                     "change of shape that its own head already has; detail_once adds the NDM "
                     "less the head's own change from the neutral's head; departure adds the "
                     "recovered normals less the head's own (on a captured expression's own head, "
                     "the recovered normal map itself). A head alone is the same under every "
                     "composition: the none columns repeat the thesis row's figure")
LIKE_FOR_LIKE = ("every metric that compares methods is computed on the pixels/texels that all "
                 "compared columns (methods, none, oracle_normals) cover; each method's own "
                 "share is its `coverage`")

#: (key, the error it is ranked by) of each detail-captured figure.
CAPTURED = {
    "ndm_uv.wrinkle": "ndm_uv.{m}.wrinkle.angular_error_deg.median",
    "ndm_image.wrinkle": "ndm_image.{m}.wrinkle.angular_error_deg.median",
    "relight_detail.wrinkle": "relight_detail.{m}.wrinkle.nmse",
    "relight_detail.skin": "relight_detail.{m}.skin.nmse",
    "relight.wrinkle": "relight.{m}.wrinkle.nmse",
    "relight.skin": "relight.{m}.nmse",
    "synthesis_held_out.wrinkle": "synthesis_held_out.{m}.wrinkle.angular_error_deg.median",
}

#: Headline rows: (label, metric pattern, unit, better).
ROWS = (
    ("NDM error, wrinkles (UV, median)", "ndm_uv.{m}.wrinkle.angular_error_deg.median", "deg", "lower"),
    ("NDM detail captured, wrinkles", "detail_captured.{m}.ndm_uv.wrinkle", "", "higher"),
    ("detail-only relit PSNR, wrinkles", "relight_detail.{m}.wrinkle.psnr_db", "dB", "higher"),
    ("detail-only relit PSNR, skin", "relight_detail.{m}.skin.psnr_db", "dB", "higher"),
    ("detail-only relighting captured, wrinkles", "detail_captured.{m}.relight_detail.wrinkle", "", "higher"),
    ("whole-result relit PSNR, skin", "relight.{m}.psnr_db", "dB", "higher"),
    ("whole-result relit PSNR, wrinkles", "relight.{m}.wrinkle.psnr_db", "dB", "higher"),
    ("whole-result relighting captured, wrinkles", "detail_captured.{m}.relight.wrinkle", "", "higher"),
    ("synthesis held-out, wrinkles (median)", "synthesis_held_out.{m}.wrinkle.angular_error_deg.median", "deg", "lower"),
    ("synthesis detail captured, wrinkles", "detail_captured.{m}.synthesis_held_out.wrinkle", "", "higher"),
    ("synthesis held-out detailed normals, skin (median)", "synthesis_held_out.{m}.detailed.skin.angular_error_deg.median", "deg", "lower"),
    ("synthesis held-out detailed normals, wrinkles (median)", "synthesis_held_out.{m}.detailed.wrinkle.angular_error_deg.median", "deg", "lower"),
    ("NDM coverage of the seen skin (UV)", "ndm_uv.{m}.coverage", "", "higher"),
    ("coarse head to true mesh (mean)", "geometry.{m}.coarse_to_true_mm.mean", "mm", "lower"),
    ("coarse head to true mesh above the chin (mean)",
     "geometry.{m}.coarse_to_true_mm.above_chin.mean", "mm", "lower"),
    ("coarse head to true mesh below the chin (mean)",
     "geometry.{m}.coarse_to_true_mm.below_chin.mean", "mm", "lower"),
)

#: Rows added per detail composition the run scored beside the thesis's (validation.run
#: relight_all and synthesis_all; facedetail.synthesis.composition): (label, metric pattern
#: with {c} and {m}, the thesis's row it follows, unit, better). A head without detail is the
#: same under every composition, so the none columns show that row's figure.
COMPOSITION_ROWS = (
    ("whole-result relit PSNR, skin ({c})", "composition.{c}.relight.{m}.psnr_db",
     "relight.{m}.psnr_db", "dB", "higher"),
    ("whole-result relit PSNR, wrinkles ({c})", "composition.{c}.relight.{m}.wrinkle.psnr_db",
     "relight.{m}.wrinkle.psnr_db", "dB", "higher"),
    ("synthesis held-out detailed normals, skin ({c})",
     "composition.{c}.synthesis_held_out.{m}.detailed.skin.angular_error_deg.median",
     "synthesis_held_out.{m}.detailed.skin.angular_error_deg.median", "deg", "lower"),
    ("synthesis held-out detailed normals, wrinkles ({c})",
     "composition.{c}.synthesis_held_out.{m}.detailed.wrinkle.angular_error_deg.median",
     "synthesis_held_out.{m}.detailed.wrinkle.angular_error_deg.median", "deg", "lower"),
    ("whole-result relighting captured, wrinkles ({c})",
     "detail_captured.{m}.composition.{c}.relight.wrinkle",
     "detail_captured.{m}.relight.wrinkle", "", "higher"),
)
RELIT_COMPOSED = COMPOSITION_ROWS[:2]      # all skin, wrinkles: each method's sentence

#: Rows of the plain-text table that are one shared number, not one per method.
SHARED = (
    ("marker triangulation RMS (mm)", "markers.triangulation_error_mm.rms"),
    ("coarse head to true mesh (mm)", "geometry.coarse_to_true_mm.mean"),
    ("alignment error, moving pixels (px)", "alignment.marker_beier_neely.moving.px.median"),
    ("no alignment, moving pixels (px)", "alignment.none.moving.px.median"),
)


def detail_captured_all(nested: dict, methods) -> dict:
    """{method: {figure: share}} for every CAPTURED figure whose none and oracle exist."""
    from validation.report.report_json import flatten

    flat = flatten({k: v for k, v in nested.items() if k != "detail_captured"})
    figures = [(name, pattern, pattern) for name, pattern in CAPTURED.items()]
    for c in nested.get("composition", {}):   # a head alone is the same under every composition
        figures.append((f"composition.{c}.relight.wrinkle",
                        f"composition.{c}.relight.{{m}}.wrinkle.nmse", CAPTURED["relight.wrinkle"]))
    out: dict = {}
    for name, pattern, bare in figures:
        e_none, e_oracle = flat.get(bare.format(m=NONE)), flat.get(pattern.format(m=ORACLE))
        for m in methods:
            v = detail_captured(e_none, flat.get(pattern.format(m=m)), e_oracle)
            if v is not None:
                out.setdefault(m, {})[name] = v
    return out


def _sentence(metrics: dict, m: str) -> str:
    key = "ndm_uv.{m}.wrinkle.angular_error_deg.median"
    e_m, e_0 = metrics.get(key.format(m=m)), metrics.get(key.format(m=NONE))
    parts = []
    if e_m is not None and e_0 is not None:
        verb = "beats" if e_m < e_0 else "loses to"
        cap = metrics.get(f"detail_captured.{m}.ndm_uv.wrinkle")
        share = f", {cap:.0%} of the achievable gain" if cap is not None else ""
        parts.append(f"{verb} no detail on the wrinkles' NDM by {abs(e_0 - e_m):.2f}° "
                     f"({e_m:.2f}° vs {e_0:.2f}°{share})")
    for label, key in (("detail-only relighting on the wrinkles", "relight_detail.{m}.wrinkle.psnr_db"),
                       ("the whole relit head on all skin", "relight.{m}.psnr_db"),
                       ("the whole relit head on the wrinkles", "relight.{m}.wrinkle.psnr_db")):
        a, b = metrics.get(key.format(m=m)), metrics.get(key.format(m=NONE))
        if a is not None and b is not None:
            parts.append(f"{label} {a - b:+.2f} dB against no detail")
    own = _own_none(metrics, m)
    for label, key in (("all skin", "relight.{m}.psnr_db"),
                       ("the wrinkles", "relight.{m}.wrinkle.psnr_db")):
        a, b = metrics.get(key.format(m=m)), metrics.get(key.format(m=own))
        if own is not None and a is not None and b is not None:
            parts.append(f"on its own head, {label} {a - b:+.2f} dB against {own}")
    ref = own or NONE                 # the head alone that the composition's details go on
    for c in compositions_scored(metrics):
        gains = [(label, metrics.get(row[1].format(c=c, m=m)), metrics.get(row[2].format(m=ref)))
                 for label, row in zip(("all skin", "the wrinkles"), RELIT_COMPOSED)]
        if all(a is not None and b is not None for _, a, b in gains):
            parts.append(f"with the {c} composition, " + ", ".join(
                f"{label} {a - b:+.2f} dB" for label, a, b in gains) + f" against {ref}")
    return f"{m}: " + ("; ".join(parts) if parts else "no comparable figures") + "."


def compositions_scored(metrics: dict) -> list[str]:
    """The compositions the run scored beside the thesis's, in the metrics' order."""
    return list(dict.fromkeys(k.split(".")[1] for k in metrics if k.startswith("composition.")))


def _rows(metrics: dict) -> list[tuple]:
    """ROWS, each scored composition's rows after the last thesis row of their group (the
    whole-result relighting, the synthesis' detailed normals): (label, pattern, the none
    columns' pattern, unit, better)."""
    rows, comps = [], compositions_scored(metrics)
    for label, pattern, unit, better in ROWS:
        rows.append((label, pattern, pattern, unit, better))
        for group in (RELIT_COMPOSED, COMPOSITION_ROWS[2:4], COMPOSITION_ROWS[4:]):
            if pattern == group[-1][2]:
                rows += [(lab.format(c=c), pat.replace("{c}", c), bare, unit_, better_)
                         for c in comps for lab, pat, bare, unit_, better_ in group]
    return rows


def _own_none(metrics: dict, m: str) -> str | None:
    """The no-detail column on method m's own coarse head where that is not ``none``'s
    (``none_stereo`` for a stereo_* method, when the run scored it), else None."""
    col = none_on(coarse_stage(m))
    return col if f"relight.{col}.psnr_db" in metrics else None


def _none_columns(metrics: dict, methods) -> list[str]:
    """none, then each other coarse stage's no-detail column the run scored."""
    return [NONE, *dict.fromkeys(c for m in methods if (c := _own_none(metrics, m)))]


def headline_block(metrics: dict, methods) -> dict:
    """The report's headline (validation.report.report_html ``headline``)."""
    cols = {**{m: m for m in methods}, **{c: c for c in _none_columns(metrics, methods)},
            "oracle": ORACLE}                                           # shown as: metric segment
    nones = set(_none_columns(metrics, methods))
    rows = []
    for label, pattern, bare, unit, better in _rows(metrics):
        values = {c: metrics.get((bare if c in nones else pattern).format(m=seg))
                  for c, seg in cols.items()}
        if any(v is not None for v in values.values()):
            rows.append({"label": label, "unit": unit, "better": better, "values": values,
                         "metric": pattern})
    return {"columns": list(cols), "rows": rows, "sentences": [_sentence(metrics, m) for m in methods],
            "notes": [f"none — {NONE_MEANS}.", f"oracle — {ORACLE_MEANS}.",
                      f"Like for like: {LIKE_FOR_LIKE}.", f"{ATTRIBUTION_MEANS}.",
                      *([f"Compositions ({', '.join(compositions_scored(metrics))}) — "
                         f"{COMPOSITION_MEANS}."] if compositions_scored(metrics) else []),
                      "Detail captured = (E_none − E_method) / (E_none − E_oracle); empty where "
                      "the oracle is no better than none (nothing achievable to share)."]}


def headline_table(metrics: dict, methods) -> str:
    """The headline numbers as a plain-text table: methods, then none (and none_stereo where
    scored) and the oracle."""
    cols = [*methods, *_none_columns(metrics, methods), ORACLE]
    w = max(16, *(len(m) + 2 for m in cols))        # a column fits its method's name
    cell = lambda v: f"{v:{w}.3f}" if v is not None else f"{'-':>{w}s}"  # noqa: E731
    lines = [f"{'metric':46s}" + "".join(f"{m:>{w}s}" for m in cols)]
    for label, key in SHARED:
        if key in metrics:
            lines.append(f"{label:46s}" + cell(metrics[key]))
    nones = set(_none_columns(metrics, methods))
    for label, pattern, bare, unit, _ in _rows(metrics):
        values = [metrics.get((bare if c in nones else pattern).format(m=c)) for c in cols]
        if all(v is None for v in values):
            continue                   # a stage this command did not run
        text = f"{label} ({unit})" if unit else label
        lines.append(f"{text:46s}" + "".join(cell(v) for v in values))
    return "\n".join(lines)
