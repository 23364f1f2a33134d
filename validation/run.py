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

import numpy as np

from facedetail.capture_format import is_complete, read_capture
from facedetail.errors import InputError
from facedetail.heap import release_freed_memory
from facedetail.images import linear_to_srgb
from facedetail.mesh_io import read_ply
from facedetail.normal_methods import NORMAL_METHODS
from facedetail.progress import progress
from facedetail.recon_format import Reconstruction, file_hash
from facedetail.reconstruct import ReconParams
from facedetail.reconstruct_workers import reconstruct_methods
from facedetail.synthesis import PrototypeSet
from synthetic_capture.truth_format import read_truth

from .report_html import write_report_html
from .report_json import flatten, report_metadata, write_report_json
from .score import Scorer, face_vertices, score_synthesis_methods

HEADLINE = (
    ("markers.triangulation_error_mm.rms", "marker triangulation RMS (mm)"),
    ("geometry.coarse_to_true_mm.mean", "coarse head to true mesh (mm)"),
    ("normals.{m}.skin.angular_error_deg.median", "normals, skin, median (deg)"),
    ("ndm_uv.{m}.wrinkle.angular_error_deg.median", "NDM, wrinkles, median (deg)"),
    ("ndm_uv.{m}.skin.angular_error_deg.median", "NDM, skin, median (deg)"),
    ("synthesis_held_out.{m}.wrinkle.angular_error_deg.median", "synthesis held-out, wrinkles (deg)"),
    ("synthesis_loo.{m}.wrinkle.angular_error_deg.median", "synthesis leave-one-out, wrinkles (deg)"),
    ("relight.{m}.psnr_db", "relit PSNR (dB)"),
)

HEATMAPS = 4   # NDM error maps in the report, per method (only these are kept in memory)

BETTER = {"*psnr*": "higher", "*ssim*": "higher", "*under_*": "higher",
          "*angular_error*": "lower", "*_mm*": "lower", "*ciede*": "lower"}


@dataclass
class RunOptions:
    preset: str = "default"
    seed: int = 0
    methods: tuple[str, ...] = ()
    relight_expressions: int = 2
    relight_lights: int = 3
    attribution: bool = True
    attribution_expressions: int = 1
    attribution_methods: tuple[str, ...] = ()  # default: every method run
    workers: int = 0                # reconstruction processes (0: one per core; 1: in process)
    overrides: dict | None = None   # rig-config overrides (the TOML layout), e.g. from a sweep
    heads: object = None            # a head module (make_head, PRESETS); default the procedural one


@dataclass
class StageClock:
    """Times each stage, and the process's peak resident memory when the stage ends."""

    seconds: dict = field(default_factory=dict)
    peak_rss_mb: dict = field(default_factory=dict)           # this process

    def __call__(self, name):
        clock = self

        class _T:
            def __enter__(self):
                self.t0 = time.perf_counter()
                print(f"[{name}] ...", file=sys.stderr, flush=True)

            def __exit__(self, *exc):
                dt = time.perf_counter() - self.t0
                clock.seconds[name] = clock.seconds.get(name, 0.0) + dt
                clock.peak_rss_mb[name] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
                release_freed_memory()   # what the stage freed must not count again later
                if exc[0] is None:
                    print(f"[{name}] done in {dt:.1f} s", file=sys.stderr, flush=True)
        return _T()


def reconstruct_all(dataset: Path, methods: list[str], out: Path, workers: int = 0,
                    peak_mb: dict | None = None) -> dict:
    """Reconstruct ``dataset`` with every method into out/recon_<method>, in ``workers``
    processes (0: one per core; 1: in this process), the expressions dealt out between them and
    each expression's markers and coarse head shared by the methods
    (facedetail.reconstruct_workers). Returns {method: its reconstruction.json doc}."""
    return reconstruct_methods(dataset, [ReconParams(method=m) for m in methods],
                               [out / f"recon_{m}" for m in methods], workers, peak_mb)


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
    methods = list(opts.methods or NORMAL_METHODS)
    unknown = [m for m in methods if m not in NORMAL_METHODS]
    if unknown:      # before the capture: a typo must not cost its minutes
        raise InputError(None, "--method", f"expected some of {', '.join(NORMAL_METHODS)}, "
                                           f"got {', '.join(unknown)}")
    if isinstance(opts.workers, bool) or not isinstance(opts.workers, int) or opts.workers < 0:
        raise InputError(None, "--workers", f"expected an integer >= 0, got {opts.workers!r}")
    dataset = out / "dataset"
    with clock("capture"):
        if not is_complete(dataset):
            run_capture(dataset, preset=opts.preset, seed=opts.seed, resume=dataset.exists(),
                        overrides=opts.overrides, heads=opts.heads)
    capture = read_capture(dataset)
    truth = read_truth(dataset)
    generic = read_ply(dataset / capture.generic_head)
    mv = capture.markers.vertex_indices
    scorer = Scorer(capture, truth)
    codes = truth.doc.get("region_codes", {"skin": 1})
    face_idx = face_vertices(generic, scorer.labels_uv, codes)
    gm_uv = generic.uv[mv]

    worker_peak: dict = {}
    with clock("reconstruct"):
        docs = reconstruct_all(dataset, methods, out, opts.workers, worker_peak)
    per_method = {m: step_seconds(d, METHOD_STEPS) for m, d in docs.items()}
    per_method["shared"] = step_seconds(docs[methods[0]], SHARED_STEPS)
    recons = {m: Reconstruction(out / f"recon_{m}") for m in methods}

    nested: dict = {"normals": {}, "ndm_uv": {}, "synthesis_held_out": {}, "synthesis_loo": {},
                    "relight": {}}
    heat: dict = {}
    with clock("score"):
        first = recons[methods[0]]
        nested["markers"] = scorer.markers(first)
        scorer.uv_truth(int(first.doc["parameters"]["uv_size"]), gm_uv)  # and the wrinkles
        nested["normals"] = scorer.normals_methods(recons)
        for m, recon in recons.items():
            nested["ndm_uv"][m], maps = scorer.ndm_uv(recon, gm_uv, keep_maps=HEATMAPS)
            heat[m] = maps
        nested["ndm_uv"]["none"], _ = scorer.ndm_uv(first, gm_uv, zero=True, keep_maps=0)

    with clock("synthesis"):        # and the coarse head's distance to each true mesh
        coarse: dict = {}
        nested.update(synthesis_all(scorer, capture, generic, recons, face_idx, first, coarse))
        nested["geometry"] = scorer.geometry(first, face_idx, known=coarse)

    with clock("retarget"):
        nested["retarget"] = retarget_all(truth, recons, opts)

    images = {}
    with clock("relight"):
        nested["relight"], images = relight_all(capture, truth, generic, recons, opts)

    if opts.attribution:
        with clock("attribution"):
            from .attribution import attribute
            nested["attribution"] = attribute(capture, truth, scorer, gm_uv,
                                              list(opts.attribution_methods or methods),
                                              opts.attribution_expressions, recons)

    nested["timings_s"] = dict(clock.seconds)
    nested["timings_s"]["total"] = float(sum(clock.seconds.values()))
    # each method's own steps (normals, UV mapping, NDM) and the steps they share, summed over
    # the expressions (CPU seconds in the workers, not wall time)
    nested["timings_s"]["reconstruct_method"] = per_method
    metrics = flatten(nested)
    meta = report_metadata(dataset_hash=file_hash(dataset / "capture.json"), seed=opts.seed,
                           extra={"preset": opts.preset, "methods": methods})
    report_dir = out / "report"
    write_report_json(report_dir / "report.json", metrics, meta)
    page = {"title": f"facedetail run — preset {opts.preset}, seed {opts.seed}",
            "metrics": metrics, "methods": methods + ["none"], "metadata": meta, "better": BETTER,
            "heatmaps": _heatmaps(heat), "images": images, "plots": _plots(nested, methods)}
    write_report_html(report_dir / "report.html", page)
    return {"metrics": metrics, "methods": methods, "report_dir": report_dir,
            "seconds": dict(clock.seconds), "peak_rss_mb": dict(clock.peak_rss_mb),
            "peak_rss_workers_mb": worker_peak,
            "workers": opts.workers or os.cpu_count() or 1}


def synthesis_all(scorer, capture, generic, recons, face_idx, coarse_of=None,
                  coarse_out=None) -> dict:
    """Each method's held-out expressions and each prototype left out in turn, synthesised
    from the others from its markers and scored: {"synthesis_held_out": {method: metrics},
    "synthesis_loo": {method: metrics}}. ``coarse_of``, ``coarse_out``: see
    score_synthesis_methods (each true mesh is indexed once for both)."""
    mv = capture.markers.vertex_indices
    held_jobs, loo_jobs = {}, {}
    for m, recon in recons.items():
        protos = PrototypeSet.from_reconstruction(recon, generic, mv)
        held = _targets(recon, capture.held_out, mv)
        if held:
            held_jobs[m] = (recon, protos, held)
        loo_jobs[m] = (recon, protos, _targets(recon, [e for e in protos.names
                                                       if e != capture.neutral], mv))
    out: dict = {"synthesis_held_out": {}, "synthesis_loo": {}}
    for key, jobs in (("synthesis_held_out", held_jobs), ("synthesis_loo", loo_jobs)):
        for m, sc in score_synthesis_methods(scorer, jobs, face_idx, keep_maps=0,
                                             coarse_of=coarse_of, coarse_out=coarse_out).items():
            out[key][m] = sc.metrics
    return out


def retarget_all(truth, recons, opts: RunOptions) -> dict:
    """Each method's NDMs moved onto the preset's second identity (thesis Fig. 26)."""
    from .retarget_score import retarget_truth, score_retarget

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
    return {m: score_retarget(r, truth, other, exprs, targets[size[m]])
            for m, r in recons.items()}


def relight_all(capture, truth, generic, recons, opts: RunOptions):
    from .relight import RelightBench, image_scores, unseen_lights

    lights = unseen_lights(capture, opts.relight_lights)
    bench = RelightBench(capture, truth, generic)
    exprs = (list(capture.held_out) + [e for e in capture.expressions
                                       if e != capture.neutral])[:opts.relight_expressions]
    exprs = [e for e in exprs if e in recons[next(iter(recons))].expressions]
    scores: dict = {}
    images: dict = {}
    acc: dict[str, list] = {}
    for e in progress(exprs, desc="relight", unit="expr"):
        ref, mask = bench.truth_images(e, lights)
        any_recon = next(iter(recons.values()))
        coarse = any_recon.coarse_mesh(e).vertices
        plain, cov = bench.recon_images(coarse, None, None, lights)
        acc.setdefault("none", []).append(image_scores(plain, ref, mask & cov))
        row = {"truth": _srgb(ref[0]), "coarse, no details": _srgb(plain[0])}
        for m, recon in recons.items():
            uv = recon.layers(e, "uv")
            imgs, cov_m = bench.recon_images(coarse, uv["ndm"], uv["ndm_valid"], lights)
            acc.setdefault(m, []).append(image_scores(imgs, ref, mask & cov_m))
            row[f"coarse + NDM ({m})"] = _srgb(imgs[0])
        images[f"relit {e}, unseen light 1"] = row
    for m, lst in acc.items():
        scores[m] = {k: float(np.mean([d[k] for d in lst])) for k in lst[0]}
    del bench                       # its scenes: the renderer's memory goes back to the system
    from synthetic_capture.rig.mitsuba_env import release_memory
    release_memory()
    return scores, images


def _srgb(img):
    return linear_to_srgb(img / max(float(np.percentile(img, 99.5)), 1e-6))


def _heatmaps(heat: dict) -> dict:
    sections = {}
    for m, maps in heat.items():
        sel = dict(list(maps.items())[:HEATMAPS])
        sections[f"NDM angular error in UV space ({m})"] = {
            "vmax": 15.0, "unit": "deg", "maps": {e: v for e, v in sel.items()}}
    return sections


def _plots(nested: dict, methods) -> list:
    from facedetail.regions import REGIONS

    plots = []
    series = {m: [nested["ndm_uv"][m].get("region", {}).get(r, {}).get("angular_error_deg", {})
                  .get("median") for r in REGIONS] for m in methods + ["none"]}
    plots.append({"title": "NDM error by face region (median, deg)", "kind": "bar",
                  "categories": list(REGIONS), "series": series, "ylabel": "deg"})
    exprs = list(nested["ndm_uv"][methods[0]].get("expression", {}))
    series = {m: [nested["ndm_uv"][m]["expression"].get(e, {}).get("wrinkle", {})
                  .get("angular_error_deg", {}).get("median") for e in exprs] for m in methods}
    plots.append({"title": "NDM error over wrinkles by expression (median, deg)", "kind": "bar",
                  "categories": exprs, "series": series, "ylabel": "deg"})
    return plots


def headline_table(metrics: dict, methods) -> str:
    """The headline numbers as a plain-text table, methods side by side."""
    cols = list(methods) + ["none"]
    w = max(16, *(len(m) + 2 for m in cols))        # a column fits its method's name
    cell = lambda v: f"{v:{w}.3f}" if v is not None else f"{'-':>{w}s}"  # noqa: E731
    lines = [f"{'metric':44s}" + "".join(f"{m:>{w}s}" for m in cols)]
    for key, label in HEADLINE:
        if "{m}" not in key:
            lines.append(f"{label:44s}" + cell(metrics.get(key)))
            continue
        lines.append(f"{label:44s}" + "".join(cell(metrics.get(key.format(m=m))) for m in cols))
    return "\n".join(lines)
