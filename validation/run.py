"""``facedetail run``: the main job, end to end on a built-in preset.

capture (synthetic_capture) -> reconstruct with every registered method (facedetail) ->
synthesise each held-out expression and each prototype left out in turn -> relight under
unseen lights -> error attribution -> score -> REPORT/report.{json,html}. Each stage's time
is recorded; a finished capture is reused (and an interrupted one resumed).
"""

from __future__ import annotations

import os
import resource
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from facedetail.acquisition.methods import METHODS, coarse_stage, default_methods
from facedetail.acquisition.reconstruct import ReconParams
from facedetail.acquisition.reconstruct_workers import reconstruct_methods
from facedetail.errors import InputError
from facedetail.formats.capture_format import STEREO_KIND, is_complete
from facedetail.formats.images import linear_to_srgb
from facedetail.formats.recon_format import Reconstruction, file_hash
from facedetail.heap import release_freed_memory
from facedetail.progress import progress
from facedetail.synthesis.composition import THESIS, check_composition, detail_maps
from facedetail.synthesis.synthesizer import PrototypeSet
from validation.relighting.relight import TARGET_MM as RELIGHT_TARGET_MM
from validation.relighting.relight import unseen_lights
from validation.report.headline import (
    ATTRIBUTION_MEANS,
    COMPOSITION_MEANS,
    LIKE_FOR_LIKE,
    NONE_MEANS,
    ORACLE_MEANS,
    detail_captured_all,
    headline_block,
)
from validation.report.regression import BETTER_DIRECTIONS
from validation.report.report_html import write_report_html
from validation.report.report_json import flatten, report_metadata, write_report_json
from validation.scoring.center_view import DetailLights, center_view_scores
from validation.scoring.comparison import NONE, ORACLE, common_valid, none_on
from validation.scoring.oracle import FACTORY as ORACLE_FACTORY
from validation.scoring.score import Scorer, ordered_map, score_synthesis_methods

BETTER = BETTER_DIRECTIONS       # which way each metric is better (the report bolds the best)


@dataclass
class RunOptions:
    preset: str = "default"
    seed: int = 0
    methods: tuple[str, ...] = ()
    relight_expressions: int = 2    # the expressions with the most wrinkle texels, rendered
    relight_lights: int = 3
    relight_spp: int = 0            # samples per pixel of the relighting (0: the capture's)
    # the detail maps the whole-result relighting puts on each head beside the thesis's NDM
    # (facedetail.synthesis.composition; "thesis" is always scored, as relight.<method>)
    compositions: tuple[str, ...] = ("departure",)
    attribution: bool = True
    attribution_expressions: int = 1
    attribution_methods: tuple[str, ...] = ()  # default: every method run
    workers: int = 0                # reconstruction processes (0: one per core; 1: in process)
    overrides: dict | None = None   # rig-config overrides (the TOML layout), e.g. from a sweep
    heads: object = None            # a head module (make_head, PRESETS); default the procedural one


def _cpu_seconds() -> float:
    """CPU time so far of this process and of its children that have ended (the workers)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), \
        resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


@dataclass
class StageClock:
    """Times each stage (wall and CPU seconds), and the process's peak resident memory when the
    stage ends."""

    seconds: dict = field(default_factory=dict)
    cpu_seconds: dict = field(default_factory=dict)           # this process and its workers
    peak_rss_mb: dict = field(default_factory=dict)           # this process

    def __call__(self, name):
        clock = self

        class _T:
            def __enter__(self):
                self.t0, self.c0 = time.perf_counter(), _cpu_seconds()
                print(f"[{name}] ...", file=sys.stderr, flush=True)

            def __exit__(self, *exc):
                dt = time.perf_counter() - self.t0
                clock.seconds[name] = clock.seconds.get(name, 0.0) + dt
                clock.cpu_seconds[name] = clock.cpu_seconds.get(name, 0.0) + \
                    _cpu_seconds() - self.c0
                clock.peak_rss_mb[name] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
                release_freed_memory()   # what the stage freed must not count again later
                if exc[0] is None:
                    print(f"[{name}] done in {dt:.1f} s", file=sys.stderr, flush=True)
        return _T()


def reconstruct_all(dataset: Path, methods: list[str], out: Path, workers: int = 0,
                    peak_mb: dict | None = None, oracle: bool = False) -> dict:
    """Reconstruct ``dataset`` with every method into out/recon_<method>, in ``workers``
    processes (0: one per core; 1: in this process), the expressions dealt out between them and
    each expression's markers and coarse head shared by the methods
    (facedetail.acquisition.reconstruct_workers); with ``oracle``, the oracle
    (validation.scoring.oracle) beside them on the same front end. Returns {method: its
    reconstruction.json doc}."""
    methods = [*methods, ORACLE] if oracle else list(methods)
    return reconstruct_methods(dataset, [ReconParams(method=m) for m in methods],
                               [out / f"recon_{m}" for m in methods], workers, peak_mb,
                               reconstructor=ORACLE_FACTORY if oracle else None)


SHARED_STEPS = ("load_s", "markers_s", "coarse_geometry_s")
METHOD_STEPS = ("normals_s", "uv_mapping_s", "ndm_s")


def step_seconds(doc: dict, steps) -> float:
    """The time a reconstruction spent in ``steps``, summed over its expressions (s)."""
    return float(sum(x["timings"].get(k, 0.0) for x in doc["expressions"].values()
                     for k in steps))


def _targets(recon: Reconstruction, names, marker_vertices) -> dict:
    out = {}
    for e in names:
        pos, found = recon.markers(e)
        coarse = recon.coarse_mesh(e).vertices
        out[e] = np.where(found[:, None], pos, coarse[marker_vertices])
    return out


def run(out: str | Path, opts: RunOptions) -> dict:
    """Run everything into ``out``; returns the report dict (also written to out/report)."""
    from synthetic_capture.capture import run_capture

    out = Path(out)
    clock = StageClock()
    methods = list(opts.methods)
    unknown = [m for m in methods if m not in METHODS]
    if unknown:      # before the capture: a typo must not cost its minutes
        raise InputError(None, "--method", f"expected some of {', '.join(METHODS)}, "
                                           f"got {', '.join(unknown)}")
    for flag, value, lo in (("--workers", opts.workers, 0),
                            ("--relight-expressions", opts.relight_expressions, 0),
                            ("--relight-spp", opts.relight_spp, 0),
                            ("relight_lights", opts.relight_lights, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            raise InputError(None, flag, f"expected an integer >= {lo}, got {value!r}")
    for c in opts.compositions:
        check_composition(c, "--composition")
    dataset = out / "dataset"
    with clock("capture"):
        if not is_complete(dataset):
            run_capture(dataset, preset=opts.preset, seed=opts.seed, resume=dataset.exists(),
                        overrides=opts.overrides, heads=opts.heads)
    scorer = Scorer.open(dataset)
    capture, truth, generic = scorer.capture, scorer.truth, scorer.generic
    methods = methods or list(default_methods(capture.has_kind(STEREO_KIND)))
    wanted = ((opts.overrides or {}).get("light") or {}).get("stereo_pattern", "none")
    if wanted != "none" and not capture.has_kind(STEREO_KIND):
        raise InputError(str(dataset / "capture.json"), "frames",
                         f"the finished capture in {dataset} has no {wanted} frames, but they "
                         "were asked for (light.stereo_pattern); run into another --out")
    face_idx, gm_uv = scorer.face_vertices, scorer.generic_uv_markers

    worker_peak: dict = {}
    with clock("reconstruct"):    # and the oracle: the methods' front end, true normals
        docs = reconstruct_all(dataset, methods, out, opts.workers, worker_peak, oracle=True)
    per_method = {m: step_seconds(d, METHOD_STEPS) for m, d in docs.items()}
    per_method["shared"] = step_seconds(docs[methods[0]], SHARED_STEPS)
    recons = {m: Reconstruction(out / f"recon_{m}") for m in methods}
    first = recons[methods[0]]
    scored = {**recons, ORACLE: Reconstruction(out / f"recon_{ORACLE}")}

    nested: dict = {}
    alternatives = [c for c in dict.fromkeys(opts.compositions) if c != THESIS]
    with clock("score"):
        nested["markers"] = scorer.markers(first)
        scorer.uv_truth(int(first.doc["parameters"]["uv_size"]), gm_uv)  # and the wrinkles
        shown = most_wrinkled(scorer, [e for e in first.expressions if e != capture.neutral],
                              opts.relight_expressions)
        lights = unseen_lights(capture, opts.relight_lights)
        nested.update(center_view_scores(
            scorer, scored, DetailLights(lights, RELIGHT_TARGET_MM, capture.light.intensity,
                                         capture.ambient), coarse_from=first, image_from=first))
        nested["ndm_uv"], heat = scorer.ndm_uv_methods(scored, gm_uv, maps_of=shown)

    with clock("synthesis"):        # and the coarse head's distance to each true mesh
        coarse: dict = {}
        nested.update(synthesis_all(scorer, capture, generic, scored, face_idx, first, coarse,
                                    held_out_only=(ORACLE,), compositions=alternatives))
        nested["geometry"] = scorer.geometry(first, face_idx, known=coarse)
        nested["geometry"].update(coarse_per_method(scorer, recons, methods, face_idx,
                                                    nested["geometry"]))

    with clock("retarget"):
        nested["retarget"] = retarget_all(truth, scored, opts)

    spp = relight_spp(truth, opts)
    with clock("relight"):
        nested["relight"], crops, composed = relight_all(
            capture, truth, generic, scored, scorer, shown, lights, spp, out / "cache",
            compositions=alternatives)
        for c, sc in composed.items():
            nested.setdefault("composition", {}).setdefault(c, {})["relight"] = sc

    if opts.attribution:
        with clock("attribution"):
            from validation.scoring.attribution import attribute
            nested["attribution"] = attribute(capture, truth, scorer, gm_uv,
                                              list(opts.attribution_methods or methods),
                                              opts.attribution_expressions, recons)
    nested["detail_captured"] = detail_captured_all(nested, methods)

    nested["timings_s"] = dict(clock.seconds)
    nested["timings_s"]["total"] = float(sum(clock.seconds.values()))
    # each method's own steps (normals, UV mapping, NDM) and the steps they share, summed over
    # the expressions (CPU seconds in the workers, not wall time)
    nested["timings_s"]["reconstruct_method"] = per_method
    metrics = flatten(nested)
    meta = report_metadata(dataset_hash=file_hash(dataset / "capture.json"), seed=opts.seed,
                           extra={"preset": opts.preset, "methods": methods,
                                  **({"head_package": str(opts.heads.path)}
                                     if hasattr(opts.heads, "package_fingerprint") else {}),
                                  "references": {NONE: NONE_MEANS, ORACLE: ORACLE_MEANS,
                                                 "attribution": ATTRIBUTION_MEANS,
                                                 "composition": COMPOSITION_MEANS},
                                  "compositions": [THESIS, *alternatives],
                                  "relight": {"spp": spp, "expressions": shown,
                                              "lights_mm": [list(map(float, p)) for p in lights]},
                                  "comparison": LIKE_FOR_LIKE})
    report_dir = out / "report"
    # none, then the other coarse stages' no-detail columns the relighting scored (none_on)
    relit_nones = [NONE, *(c for c in nested.get("relight", {}) if c.startswith(none_on("")))]
    write_report_json(report_dir / "report.json", metrics, meta)
    page = {"title": f"facedetail run — preset {opts.preset}, seed {opts.seed}",
            "metrics": metrics, "methods": methods + [*relit_nones, ORACLE], "metadata": meta,
            "better": BETTER, "headline": headline_block(metrics, methods),
            "crops": crops, "crop_heatmaps": _crop_heatmaps(heat, shown, scorer),
            "heatmaps": _heatmaps(heat), "plots": _plots(nested, methods)}
    write_report_html(report_dir / "report.html", page)
    return {"metrics": metrics, "methods": methods, "report_dir": report_dir,
            "seconds": dict(clock.seconds), "cpu_seconds": dict(clock.cpu_seconds),
            "peak_rss_mb": dict(clock.peak_rss_mb),
            "peak_rss_workers_mb": worker_peak,
            "workers": opts.workers or os.cpu_count() or 1}


def coarse_per_method(scorer, recons: dict, methods: list, face_idx, first_geometry: dict):
    """geometry.<method>.coarse_to_true_mm for every method: measured once per coarse stage
    (methods.coarse_stage; the methods of a stage share their heads), the first method's
    from ``first_geometry``."""
    per_stage = {coarse_stage(methods[0]): first_geometry["coarse_to_true_mm"]}
    out = {}
    for m in methods:
        st = coarse_stage(m)
        if st not in per_stage:
            per_stage[st] = scorer.geometry(recons[m], face_idx)["coarse_to_true_mm"]
        out[m] = {"coarse_to_true_mm": per_stage[st]}
    return out


def synthesis_all(scorer, capture, generic, recons, face_idx, coarse_of=None,
                  coarse_out=None, held_out_only=(), compositions=()) -> dict:
    """Each method's held-out expressions and each prototype left out in turn, synthesised
    from the others from its markers and scored: {"synthesis_held_out": {method: metrics},
    "synthesis_loo": {method: metrics}}. ``coarse_of``, ``coarse_out``: see
    score_synthesis_methods (each true mesh is indexed once for both); ``held_out_only``: the
    columns without the leave-one-out (the oracle: its bound is the held-out one's). Each of
    ``compositions`` (beside the thesis's NDMs) synthesises the held-out expressions again
    from its prototypes' detail maps and scores their detailed normals:
    {"composition": {name: {"synthesis_held_out": {method: {"detailed": ...}}}}}."""
    mv = capture.markers.vertex_indices
    held_jobs, loo_jobs = {}, {}
    for m, recon in recons.items():
        protos = PrototypeSet.from_reconstruction(recon, generic, mv)
        held = _targets(recon, capture.held_out, mv)
        if held:
            held_jobs[m] = (recon, protos, held)
        if m not in held_out_only:
            loo_jobs[m] = (recon, protos, _targets(recon, [e for e in protos.names
                                                           if e != capture.neutral], mv))
    out: dict = {"synthesis_held_out": {}, "synthesis_loo": {}}
    for key, jobs in (("synthesis_held_out", held_jobs), ("synthesis_loo", loo_jobs)):
        for m, sc in score_synthesis_methods(scorer, jobs, face_idx, keep_maps=0,
                                             coarse_of=coarse_of, coarse_out=coarse_out).items():
            out[key][m] = sc.metrics
    for c in compositions:        # the maps are not NDMs: only their detailed normals count
        jobs = {m: (recon, PrototypeSet.from_reconstruction(recon, generic, mv, composition=c),
                    held) for m, (recon, _, held) in held_jobs.items()}
        scores = score_synthesis_methods(scorer, jobs, face_idx, keep_maps=0, detailed_only=True)
        out.setdefault("composition", {})[c] = {"synthesis_held_out": {
            m: {"detailed": sc.metrics["detailed"]} for m, sc in scores.items()}}
    return out


def retarget_all(truth, recons, opts: RunOptions) -> dict:
    """Each method's NDMs moved onto the preset's second identity (thesis Fig. 26)."""
    from validation.scoring.retarget_score import retarget_truth, score_retarget

    if opts.heads is None:
        from synthetic_capture import head as heads
    else:
        heads = opts.heads
    preset = heads.PRESETS[opts.preset]
    if len(preset.identities) < 2:
        return {}
    other = heads.make_head(opts.seed + int(preset.identities[1]), preset.resolution)
    exprs = [e for e in truth.expressions if e != truth.neutral][:4]
    size = {m: int(r.doc["parameters"]["uv_size"]) for m, r in recons.items()}
    targets = {t: retarget_truth(truth, other, exprs, t) for t in set(size.values())}
    names = list(recons)
    return dict(zip(names, ordered_map(
        lambda m: score_retarget(recons[m], truth, other, exprs, targets[size[m]]), names)))


def most_wrinkled(scorer, expressions: list[str], n: int) -> list[str]:
    """The ``n`` of ``expressions`` with the most true wrinkle texels (the relit and pictured
    ones: where details can show), in that order; ties in the given order."""
    count = {e: int(scorer.wrinkles(e).sum()) for e in expressions}
    return sorted(expressions, key=lambda e: -count[e])[:max(0, n)]


def relight_spp(truth, opts: RunOptions) -> int:
    """The relighting's samples per pixel: the option's, else the capture's ``render.spp``."""
    if opts.relight_spp:
        return int(opts.relight_spp)
    rig = truth.doc.get("generator", {}).get("rig", {})
    return int(rig.get("render", {}).get("spp", 8))


def relight_all(capture, truth, generic, recons, scorer, exprs, lights, spp: int,
                cache: Path | None = None, compositions=()):
    """Whole-result relighting of ``exprs`` under ``lights`` (relight.RelightBench): each
    reconstruction's own coarse head with its NDM (the thesis's composition, Fig. 13), and
    with the detail map of each of ``compositions`` (facedetail.synthesis.composition); the
    first reconstruction's coarse head alone (``none``), and each other coarse stage's head
    alone (``none_<stage>``, e.g. ``none_stereo``: what a stereo method's details are judged
    against on its own head); all scored like for like on all skin and on the wrinkle pixels;
    the truth's renders kept in ``cache`` (RelightBench). Returns (scores by column, crops
    around the wrinkles under the first light for the report, {composition: scores by
    method})."""
    from validation.relighting.relight import (
        RelightBench,
        image_scores,
        peak_of,
        wrinkle_box,
    )

    bench = RelightBench(capture, truth, generic, spp=spp, cache=cache)
    bare, stages = {}, set()        # no detail, on one head per coarse stage: column -> method
    for m in recons:
        if coarse_stage(m) not in stages:
            bare[none_on(coarse_stage(m)) if stages else NONE] = m
            stages.add(coarse_stage(m))
    acc: dict[str, list] = {}
    crops: dict = {}
    composed = {}                   # column -> (composition, method)
    neutral = {m: recon.coarse_mesh(capture.neutral).vertices
               for m, recon in recons.items()} if compositions else {}
    bare_cols = [c for c in bare if c != NONE]      # none_stereo: pictured beside its methods
    for e in progress(exprs, desc="relight", unit="expr"):
        ref, mask, tv = bench.truth_images(e, lights)
        heads = {m: recon.coarse_mesh(e).vertices for m, recon in recons.items()}
        imgs = {col: bench.recon_images(heads[m], None, None, lights) for col, m in bare.items()}
        for m, recon in recons.items():
            uv = recon.layers(e, "uv")
            imgs[m] = bench.recon_images(heads[m], uv["ndm"], uv["ndm_valid"], lights)
            for c in compositions:
                composed[col := f"{m} ({c})"] = (c, m)
                raster = bench.head_normals(uv["ndm"].shape[0])
                imgs[col] = bench.recon_images(
                    heads[m], detail_maps(c, uv, heads[m], neutral[m], raster), uv["ndm_valid"],
                    lights)
        common = common_valid([cov for _, cov in imgs.values()], mask)
        wrinkle = common & scorer._wrinkle_pixels(e, tv)
        peak = peak_of(ref, common)

        def scores(m):        # the columns in threads: SSIM and CIEDE2000 are numpy's work
            img, cov = imgs[m]  # a composition's column: PSNR and NMSE (SSIM, ΔE: 1.8 s each)
            sc = image_scores(img, ref, common, peak, full=m not in composed)
            sc["coverage"] = float((cov & mask).sum() / max(int(mask.sum()), 1))
            if wrinkle.any():
                sc["wrinkle"] = image_scores(img, ref, wrinkle, peak, full=False)
            return sc
        for m, sc in zip(imgs, ordered_map(scores, list(imgs))):
            acc.setdefault(m, []).append((e, sc))
        box = wrinkle_box(wrinkle)
        if box is not None:
            row = {"truth": ref[0]} | {m: imgs[m][0][0] for m in [NONE, *bare_cols, *recons,
                                                                    *composed]}
            crops[f"{e}: relit under unseen light 1, around the wrinkles"] = {
                k: _srgb(v[box], peak) for k, v in row.items()}
    del bench                       # its scenes: the renderer's memory goes back to the system
    from synthetic_capture.rig.mitsuba_env import release_memory
    release_memory()
    scores, by_composition = {}, {}
    for col, rows in acc.items():
        mean = _mean_dicts([sc for _, sc in rows])
        mean["expression"] = {e: {"psnr_db": sc["psnr_db"],
                                  **({"wrinkle": {"psnr_db": sc["wrinkle"]["psnr_db"]}}
                                     if "wrinkle" in sc else {})} for e, sc in rows}
        if col in composed:
            c, m = composed[col]
            by_composition.setdefault(c, {})[m] = mean
        else:
            scores[col] = mean
    return scores, crops, by_composition


def _mean_dicts(rows: list[dict]) -> dict:
    """The mean of each (nested) number over dicts of one layout; a key missing from some
    (an expression without wrinkles) is the mean of those that have it."""
    out = {}
    for k in dict.fromkeys(k for r in rows for k in r):
        vals = [r[k] for r in rows if k in r]
        out[k] = _mean_dicts(vals) if isinstance(vals[0], dict) else float(np.mean(vals))
    return out


def _srgb(img, peak: float | None = None):
    """Display encoding of a linear render, on the scale ``peak`` (default its own)."""
    scale = peak or float(np.percentile(img, 99.5))
    return linear_to_srgb(np.clip(img / max(scale, 1e-6), 0.0, 1.0))


def _heatmaps(heat: dict) -> dict:
    """The UV NDM error maps of the pictured expressions, one row per column."""
    return {f"NDM angular error in UV space ({m})": {"vmax": 15.0, "unit": "deg", "maps": maps}
            for m, maps in heat.items() if maps}


def _crop_heatmaps(heat: dict, shown: list[str], scorer) -> dict:
    """The same maps cut around each pictured expression's wrinkles, every column side by side."""
    from validation.relighting.relight import wrinkle_box

    out = {}
    for e in shown:
        some = next((maps[e] for maps in heat.values() if e in maps), None)
        if some is None:
            continue
        T = some[0].shape[0]
        wr = cv2.resize(scorer.wrinkles(e).astype(np.uint8), (T, T),
                        interpolation=cv2.INTER_NEAREST).astype(bool)
        box = wrinkle_box(wr, size=max(64, T // 3))
        if box is None:
            continue
        out[f"{e}: NDM angular error in UV space, around the wrinkles"] = {
            "vmax": 15.0, "unit": "deg",
            "maps": {m: (maps[e][0][box], maps[e][1][box]) for m, maps in heat.items() if e in maps}}
    return out


def _plots(nested: dict, methods) -> list:
    from facedetail.synthesis.regions import REGIONS

    cols = {m: m for m in [*methods, NONE] if m in nested["ndm_uv"]}
    if ORACLE in nested["ndm_uv"]:
        cols["oracle"] = ORACLE            # the report draws the "oracle" series as the bound
    plots = []
    series = {c: [nested["ndm_uv"][m].get("region", {}).get(r, {}).get("angular_error_deg", {})
                  .get("median") for r in REGIONS] for c, m in cols.items()}
    plots.append({"title": "NDM error by face region (median, deg)", "kind": "bar",
                  "categories": list(REGIONS), "series": series, "ylabel": "deg"})
    exprs = [e for e in nested["ndm_uv"][methods[0]].get("expression", {})
             if "wrinkle" in nested["ndm_uv"][methods[0]]["expression"][e]]
    series = {c: [nested["ndm_uv"][m]["expression"].get(e, {}).get("wrinkle", {})
                  .get("angular_error_deg", {}).get("median") for e in exprs]
              for c, m in cols.items()}
    plots.append({"title": "NDM error over wrinkles by expression (median, deg)", "kind": "hbar",
                  "categories": exprs, "series": series, "ylabel": "deg"})
    return plots
