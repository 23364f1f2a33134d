"""Benchmark of `facedetail capture` on the default preset.

Prints seconds per view, the peak memory of the process, the time of each stage, and the ratio
of the whole capture's time to (views × the steady-state time of one bare ``mi.render`` of the
same scene, measured in this process afterwards). Target: ratio <= 1.3 (the pipeline's own
overhead under 30 %).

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
import statistics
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


def bare_render_seconds(plan, heads, repeats: int = 3) -> tuple[float, float]:
    """Median wall and CPU time of one bare mi.render (the center view) of the capture's
    scene (the last prototype's geometry), after one warm-up render."""
    from synthetic_capture.rig.scene import MeshScene, Surface

    cfg = plan.cfg
    head = heads.make_head(plan.head_seed, plan.head_preset.resolution)
    geom = head.geometry(plan.controls[plan.prototypes[-1]])
    n = vertex_normals(geom.detailed, head.faces)
    sc = MeshScene(cfg.cameras_cv(), head.faces, head.uv, geom.detailed, n, head.albedo(),
                   cfg.light, ambient=cfg.ambient, surface=Surface(cfg.reflectance),
                   spp=cfg.render.spp, sampler=cfg.render.sampler)
    mi = sc.mi
    wall, cpu = [], []
    for i in range(repeats + 1):  # the first compiles kernels
        t0, c0 = time.perf_counter(), time.process_time()
        img = mi.render(sc.scene, sensor=1, spp=cfg.render.spp, seed=i)
        img.numpy()  # wait for the result
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall[1:]), statistics.median(cpu[1:])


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
        bare, bare_cpu = bare_render_seconds(plan, heads)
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
    print(f"  bare mi.render     {bare:8.3f} s per view (steady state, same scene; "
          f"{bare_cpu:.3f} CPU s)")
    print(f"  ratio              {total / (views * bare):8.2f}   (wall; target <= 1.30)")
    print(f"  ratio (CPU time)   {cpu_total / (views * bare_cpu):8.2f}   (less sensitive to "
          f"other load on the machine)")
    print(f"  machine load       {os.getloadavg()[0]:8.2f}   (1-minute load average at the end)")
    print(f"  peak memory        {peak_mb:8.0f} MB (process max RSS)")
    print(f"  dataset size       {size_mb:8.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
