"""Benchmark of `facedetail capture` on the default preset.

Prints seconds per view, the peak memory of the process, the time of each stage, and the ratio
of the whole capture's time to a bare Mitsuba pass that does the same unavoidable work in the
same process afterwards: every expression's geometry update of one scene (so the same BVH
rebuilds) and the same views at the same sample count, with no truth, sensor model or files.
Target (issue #17): ratio <= 1.3 (the pipeline's own overhead under 30 %).

    python benchmarks/capture.py [--preset default] [--out DIR] [--analytic] [--seed N]

Uses the procedural head package when it is complete, else (or with --analytic) the analytic
sphere head of synthetic_capture.rig.analytic.
"""

from __future__ import annotations

import argparse
import importlib
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("FACEDETAIL_QUIET", "1")

from facedetail.formats.capture_format import VIEWS  # noqa: E402
from facedetail.formats.mesh_io import vertex_normals  # noqa: E402
from synthetic_capture.capture import plan_capture, run_capture  # noqa: E402
from synthetic_capture.rig import analytic  # noqa: E402


def _heads(force_analytic: bool):
    if force_analytic:
        return analytic
    try:
        heads = importlib.import_module("synthetic_capture.head")
        if hasattr(heads, "make_head") and hasattr(heads, "PRESETS"):
            return heads
    except ImportError:
        pass
    return analytic


def bare_capture_seconds(plan, heads) -> tuple[float, float]:
    """Wall and CPU seconds of the bare Mitsuba work a capture cannot avoid: for every
    expression, the same geometry update of one scene (so the same BVH rebuilds) and a render
    of each view at the same sample count — no truth, no sensor model, no files. The head's
    own geometry is computed outside the timers."""
    from synthetic_capture.rig.scene import MeshScene, Surface

    cfg = plan.cfg
    head = heads.make_head(plan.head_seed, plan.head_preset.resolution)
    sc = None
    wall = cpu = 0.0
    for i, e in enumerate(plan.order):
        geom = head.geometry(plan.controls[e])
        n = vertex_normals(geom.detailed, head.faces)
        if sc is None:
            sc = MeshScene(cfg.cameras_cv(), head.faces, head.uv, geom.detailed, n, head.albedo(),
                           cfg.light, ambient=cfg.ambient, surface=Surface(cfg.reflectance),
                           spp=cfg.render.spp, sampler=cfg.render.sampler)
            sc.render_rgb(VIEWS[0], seed=0)         # compiles the kernels, as a capture does once
        t0, c0 = time.perf_counter(), time.process_time()
        sc.set_geometry(geom.detailed, n)
        for v in VIEWS:
            sc.render_rgb(v, seed=i)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
    return wall, cpu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="default")
    ap.add_argument("--out", help="dataset folder (default: a temporary one, removed after)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--analytic", action="store_true", help="use the analytic sphere head")
    ap.add_argument("--spp", type=int, help="override the preset's samples per pixel")
    args = ap.parse_args(argv)
    heads = _heads(args.analytic)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_capture_")) / "ds"
    tmp = None if args.out else out.parent
    overrides = {"render": {"spp": args.spp}} if args.spp else None
    try:
        c0 = time.process_time()
        stats = run_capture(out, preset=args.preset, seed=args.seed, heads=heads,
                            overrides=overrides)
        cpu_total = time.process_time() - c0
        plan, _ = plan_capture(args.preset, None, args.seed, overrides, heads)
        bare, bare_cpu = bare_capture_seconds(plan, heads)
        size_mb = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1e6
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    views = stats.views_rendered
    total = stats.seconds["total"]
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    cam = plan.cfg.cameras["center"]
    print(f"capture benchmark: preset {args.preset}, head {heads.__name__} "
          f"({plan.head_preset.resolution}), {len(plan.order)} expressions x {len(VIEWS)} views "
          f"= {views} views at {cam.width}x{cam.height}, {plan.cfg.render.spp} spp, "
          f"{os.cpu_count()} CPUs")
    print(f"  whole capture      {total:8.1f} s   ({total / views:.2f} s per view)")
    for key in ("head", "scene", "geometry", "normals", "render", "sensor", "write"):
        if key in stats.seconds:
            print(f"    {key:<16} {stats.seconds[key]:8.1f} s")
    print(f"  bare capture       {bare:8.1f} s   (the same geometry updates and renders, "
          f"nothing else; {bare_cpu:.1f} CPU s)")
    print(f"  ratio              {total / bare:8.2f}   (wall; target <= 1.30)")
    print(f"  ratio (CPU time)   {cpu_total / bare_cpu:8.2f}   (less sensitive to other load "
          f"on the machine)")
    print(f"  machine load       {os.getloadavg()[0]:8.2f}   (1-minute load average at the end)")
    print(f"  peak memory        {peak_mb:8.0f} MB (process max RSS)")
    print(f"  dataset size       {size_mb:8.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
