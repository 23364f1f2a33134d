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
from facedetail.errors import FaceDetailError, InputError
from facedetail.images import linear_to_srgb
from facedetail.mesh_io import read_ply
from facedetail.normal_methods import NORMAL_METHODS
from facedetail.progress import progress
from facedetail.recon_format import Reconstruction, file_hash
from facedetail.reconstruct import ReconParams, reconstruct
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
    workers: int = 0                # processes reconstructing methods at once (0: the cores)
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
                if exc[0] is None:
                    print(f"[{name}] done in {dt:.1f} s", file=sys.stderr, flush=True)
        return _T()


_ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OPENCV_FOR_THREADS_NUM")


def _peak_mb(pid: int) -> float:
    """A live process's peak resident memory so far (Linux VmHWM), MB; 0 if unknown."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def reconstruct_all(dataset: Path, methods: list[str], out: Path, workers: int = 0,
                    peak_mb: dict | None = None):
    """Reconstruct ``dataset`` with every method into out/recon_<method>, ``workers`` methods at
    a time (0: one per core), each in its own ``facedetail reconstruct`` process with one thread
    (1: in this process, in order). Yields (method, seconds) as each finishes, with a progress
    bar over the methods; a failed method raises FaceDetailError with its error line.
    ``peak_mb`` (the dict, if given) receives each worker's peak resident memory in MB (its
    VmHWM, polled; not known for methods run in this process)."""
    import subprocess

    workers = min(workers or os.cpu_count() or 1, len(methods))
    bar = progress(desc="reconstruct", total=len(methods), unit="method")
    todo, running = list(methods), {}
    try:
        if workers <= 1:
            for m in methods:
                t0 = time.perf_counter()
                reconstruct(read_capture(dataset), ReconParams(method=m), out / f"recon_{m}")
                bar.update(1)
                yield m, time.perf_counter() - t0
            return
        env = dict(os.environ, FACEDETAIL_QUIET="1", **{k: "1" for k in _ONE_THREAD})
        while todo or running:
            while todo and len(running) < workers:
                m = todo.pop(0)
                cmd = [sys.executable, "-m", "facedetail.cli", "reconstruct", str(dataset),
                       "--method", m, "--out", str(out / f"recon_{m}")]
                running[m] = (subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL,
                                               stderr=subprocess.PIPE, text=True),
                              time.perf_counter())
            if peak_mb is not None:
                for m, (p, _) in running.items():
                    peak_mb[m] = max(peak_mb.get(m, 0.0), _peak_mb(p.pid))
            done = next((m for m, (p, _) in running.items() if p.poll() is not None), None)
            if done is None:
                time.sleep(0.2)
                continue
            proc, t0 = running.pop(done)
            err = proc.stderr.read().strip()
            if proc.returncode != 0:
                raise FaceDetailError(f"reconstruct --method {done} failed (exit "
                                      f"{proc.returncode}): {err.splitlines()[-1] if err else ''}")
            bar.update(1)
            yield done, time.perf_counter() - t0
    finally:  # a failure, an interrupt or an abandoned generator: no worker outlives the stage
        for p, _ in running.values():
            p.kill()
            p.wait()
        bar.close()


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

    per_method, worker_peak = {}, {}
    with clock("reconstruct"):
        for m, seconds in reconstruct_all(dataset, methods, out, opts.workers, worker_peak):
            per_method[m] = seconds
    recons = {m: Reconstruction(out / f"recon_{m}") for m in methods}

    nested: dict = {"normals": {}, "ndm_uv": {}, "synthesis_held_out": {}, "synthesis_loo": {},
                    "relight": {}}
    heat: dict = {}
    with clock("score"):
        first = recons[methods[0]]
        nested["markers"] = scorer.markers(first)
        nested["geometry"] = scorer.geometry(first, face_idx)
        for m, recon in recons.items():
            nested["normals"][m] = scorer.normals(recon)
            nested["ndm_uv"][m], maps = scorer.ndm_uv(recon, gm_uv)
            heat[m] = maps
        nested["ndm_uv"]["none"], _ = scorer.ndm_uv(first, gm_uv, zero=True)

    with clock("synthesis"):
        held_jobs, loo_jobs = {}, {}
        for m, recon in recons.items():
            protos = PrototypeSet.from_reconstruction(recon, generic, mv)
            held = _targets(recon, capture.held_out, mv)
            if held:
                held_jobs[m] = (recon, protos, held)
            loo_jobs[m] = (recon, protos, _targets(recon, [e for e in protos.names
                                                           if e != capture.neutral], mv))
        for key, jobs in (("synthesis_held_out", held_jobs), ("synthesis_loo", loo_jobs)):
            for m, sc in score_synthesis_methods(scorer, jobs, face_idx).items():
                nested[key][m] = sc.metrics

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
                                              opts.attribution_expressions)

    nested["timings_s"] = dict(clock.seconds)
    nested["timings_s"]["total"] = float(sum(clock.seconds.values()))
    nested["timings_s"]["reconstruct_method"] = per_method   # each method's own time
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
            "workers": min(opts.workers or os.cpu_count() or 1, len(methods))}


def retarget_all(truth, recons, opts: RunOptions) -> dict:
    """Each method's NDMs moved onto the preset's second identity (thesis Fig. 26)."""
    from .retarget_score import score_retarget

    if opts.heads is None:
        from synthetic_capture import head as heads
    else:
        heads = opts.heads
    preset = heads.PRESETS[opts.preset]
    if len(preset.identities) < 2:
        return {}
    other = heads.make_head(opts.seed + int(preset.identities[1]), preset.resolution)
    exprs = [e for e in truth.expressions if e != truth.neutral][:4]
    return {m: score_retarget(r, truth, other, exprs) for m, r in recons.items()}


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
    return scores, images


def _srgb(img):
    return linear_to_srgb(img / max(float(np.percentile(img, 99.5)), 1e-6))


def _heatmaps(heat: dict) -> dict:
    sections = {}
    for m, maps in heat.items():
        sel = dict(list(maps.items())[:4])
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
