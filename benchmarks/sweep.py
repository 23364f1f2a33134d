"""Benchmark of `facedetail sweep`: a 4-point tiny sweep (light.elevation_deg=10,30 ×
cameras.baseline_deg=15,25, method thesis) on the default LocalCluster against the same 4 points
run one after another in one process (``scheduler="inprocess"``: the same tasks, no Dask).

Each run starts in a fresh Python process with an empty output folder, and its wall time is
that of ``run_sweep`` in it: planning, the cluster's start (worker processes importing Mitsuba)
and shutdown, capture, reconstruction and scoring. The pair is run ``--repeats`` times
(serial first, so Dr.Jit's on-disk kernel cache is warm for both after the first pair); the
best of each is compared. Target: cluster <= 0.7 × serial on 2 cores.

    python benchmarks/sweep.py [--repeats 2] [--workers N] [--analytic]

Uses the procedural head package when it is complete, else (or with --analytic) the analytic
sphere with 10 mm markers of tests/sweep_heads.py, on which the whole pipeline runs too.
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
TESTS = Path(__file__).resolve().parents[1] / "tests"


def head_package_complete() -> bool:
    try:
        heads = importlib.import_module("synthetic_capture.head")
    except ImportError:
        return False
    return hasattr(heads, "make_head") and hasattr(heads, "PRESETS")


def child(mode: str, out: str, heads: str, workers: int | None) -> None:
    sys.path.insert(0, str(TESTS))  # sweep_heads, for this process and its workers
    from validation.studies.sweep import SweepOptions, run_sweep

    opts = SweepOptions(preset="tiny", methods=("thesis",), workers=workers, heads=heads,
                        scheduler="inprocess" if mode == "serial" else None)
    t0, c0 = time.perf_counter(), _cpu_s()
    res = run_sweep(out, VARY, opts)
    wall = time.perf_counter() - t0
    print(json.dumps({"wall_s": wall, "cpu_s": _cpu_s() - c0, "counts": res.counts,
                      "cluster": {k: v for k, v in res.cluster.items() if k != "threads"},
                      "errors": sorted({r["error"] for r in res.rows if r["error"]})}))


def _cpu_s() -> float:
    """CPU seconds of this process (its own threads; a cluster's workers are not counted)."""
    import resource
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run_child(mode: str, out: Path, heads: str, workers: int | None) -> dict:
    cmd = [sys.executable, __file__, "--child", mode, str(out), "--heads", heads] \
        + (["--workers", str(workers)] if workers else [])
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, check=False)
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
    ap.add_argument("--analytic", action="store_true", help="the analytic sphere head")
    ap.add_argument("--child", nargs=2, metavar=("MODE", "OUT"), help=argparse.SUPPRESS)
    ap.add_argument("--heads", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child[0], args.child[1], args.heads, args.workers)
        return
    heads = "sweep_heads" if args.analytic or not head_package_complete() \
        else "synthetic_capture.head"
    from validation.studies.sweep_cluster import available_cores

    print(f"cores available: {available_cores()}; 4 points of the tiny preset, method thesis; "
          f"capture, reconstruction and scoring; head generator {heads}")
    best = {"serial": float("inf"), "cluster": float("inf")}
    serial_cpu = 0.0
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        for rep in range(args.repeats):
            for mode in ("serial", "cluster"):
                r = run_child(mode, Path(tmp) / f"{mode}{rep}", heads, args.workers)
                if r["counts"]["failed"]:
                    sys.exit(f"{mode}: {r['counts']['failed']} tasks failed: {r['errors']}")
                if mode == "serial" and r["wall_s"] < best[mode]:
                    serial_cpu = r["cpu_s"]
                best[mode] = min(best[mode], r["wall_s"])
                print(f"  run {rep + 1} {mode:8s} sweep {r['wall_s']:7.2f} s  (process "
                      f"{r['process_s']:6.2f} s)  {r['cluster']}")
    ratio = best["cluster"] / best["serial"]
    busy = serial_cpu / best["serial"]
    print(f"serial (one process): {best['serial']:.2f} s, {busy:.2f} cores busy on average (its "
          f"render and scoring threads): 2 cores can do at best {busy / 2:.2f} of it")
    print(f"LocalCluster:         {best['cluster']:.2f} s")
    print(f"ratio cluster/serial: {ratio:.2f}  (target <= {TARGET}: "
          f"{'met' if ratio <= TARGET else 'NOT met'})")


if __name__ == "__main__":
    main()
