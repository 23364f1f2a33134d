"""Benchmark of `facedetail sweep`: a 4-point tiny sweep (light.elevation_deg=10,30 ×
cameras.baseline_deg=15,25, method thesis) on the default LocalCluster against the same 4 points
run one after another in one process (``scheduler="inprocess"``: the same tasks, no Dask).

Each run starts in a fresh Python process with an empty output folder, and its wall time is
that of ``run_sweep`` in it: planning, the cluster's start (worker processes importing Mitsuba)
and shutdown, capture, reconstruction and scoring. The pair is run ``--repeats`` times
(serial first, so Dr.Jit's on-disk kernel cache is warm for both after the first pair); the
best of each is compared. Target: cluster <= 0.7 × serial on 2 cores.

    python benchmarks/sweep.py [--repeats 2] [--workers N] [--stub]

Uses the procedural head package when it is complete. ``--stub`` (or, automatically, when the
head package is not there yet) runs the analytic sphere head of synthetic_capture.rig.analytic
with the captures only and a trivial method stage — it measures the cluster on the rendering,
not the whole pipeline, and says so.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("FACEDETAIL_QUIET", "1")

VARY = ["light.elevation_deg=10,30", "cameras.baseline_deg=15,25"]
TARGET = 0.7


def head_package_complete() -> bool:
    try:
        heads = importlib.import_module("synthetic_capture.head")
    except ImportError:
        return False
    return hasattr(heads, "make_head") and hasattr(heads, "PRESETS")


def stub_evaluator(dataset, method, recon_dir):
    """The method stage of --stub: reads the dataset's center image (no reconstruction)."""
    from facedetail.capture_format import read_capture

    cap = read_capture(dataset)
    return {"normals.%s.skin.angular_error_deg.median" % method:
            float(cap.load_image(cap.neutral, "center", "png").mean())}


def child(mode: str, out: str, stub: bool, workers: int | None) -> None:
    from validation.sweep import SweepOptions, run_sweep

    opts = SweepOptions(preset="tiny", methods=("thesis",), workers=workers,
                        scheduler="inprocess" if mode == "serial" else None,
                        heads="synthetic_capture.rig.analytic" if stub else
                        "synthetic_capture.head",
                        evaluator=stub_evaluator if stub else None)
    t0 = time.perf_counter()
    res = run_sweep(out, VARY, opts)
    wall = time.perf_counter() - t0
    print(json.dumps({"wall_s": wall, "counts": res.counts,
                      "cluster": {k: v for k, v in res.cluster.items() if k != "threads"},
                      "errors": sorted({r["error"] for r in res.rows if r["error"]})}))


def run_child(mode: str, out: Path, stub: bool, workers: int | None) -> dict:
    cmd = [sys.executable, __file__, "--child", mode, str(out)] + (["--stub"] if stub else []) \
        + (["--workers", str(workers)] if workers else [])
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    process_s = time.perf_counter() - t0
    if p.returncode != 0:
        sys.exit(f"{mode} run failed:\n{p.stderr[-3000:]}")
    res = json.loads(p.stdout.strip().splitlines()[-1])
    res["process_s"] = process_s
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--workers", type=int, help="LocalCluster workers (default: one per core)")
    ap.add_argument("--stub", action="store_true", help="analytic head, captures only")
    ap.add_argument("--child", nargs=2, metavar=("MODE", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child[0], args.child[1], args.stub, args.workers)
        return
    stub = args.stub or not head_package_complete()
    from validation.sweep import available_cores

    print(f"cores available: {available_cores()}; 4 points of the tiny preset, method thesis; "
          + ("STUB: analytic sphere head, captures only, no reconstruction"
             if stub else "full pipeline: capture, reconstruction, scoring"))
    best = {"serial": float("inf"), "cluster": float("inf")}
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        for rep in range(args.repeats):
            for mode in ("serial", "cluster"):
                r = run_child(mode, Path(tmp) / f"{mode}{rep}", stub, args.workers)
                if r["counts"]["failed"]:
                    sys.exit(f"{mode}: {r['counts']['failed']} tasks failed: {r['errors']}")
                best[mode] = min(best[mode], r["wall_s"])
                print(f"  run {rep + 1} {mode:8s} sweep {r['wall_s']:7.2f} s  (process "
                      f"{r['process_s']:6.2f} s)  {r['cluster']}")
    ratio = best["cluster"] / best["serial"]
    print(f"serial (one process): {best['serial']:.2f} s")
    print(f"LocalCluster:         {best['cluster']:.2f} s")
    print(f"ratio cluster/serial: {ratio:.2f}  (target <= {TARGET}: "
          f"{'met' if ratio <= TARGET else 'NOT met'})")


if __name__ == "__main__":
    main()
