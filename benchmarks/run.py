"""The main job's budget (issue #17): `facedetail run` on the default preset, 2 cores —
cold (no dataset yet) in <= 480 s wall and <= 4 GB for all its processes at once, and run again
on the same folder (the capture reused: a method developer's loop) in <= 240 s. Prints each
stage's seconds, its share and the peak resident memory at its end, for both runs, and the
dataset's size on disk per expression (frames and truth apart).

    python benchmarks/run.py [--preset default] [--out runs/bench] [--fresh] [--no-rerun]
"""

import argparse
import os
import resource
import shutil
import time
from pathlib import Path

from validation.run import RunOptions, run

COLD_S, RERUN_S, PEAK_MB = 480.0, 240.0, 4096.0


def _stages(res: dict, total: float) -> None:
    print(f"{'stage':24s}{'seconds':>10s}{'share':>8s}{'cores busy':>12s}{'peak RSS (MB)':>16s}")
    for k, v in res["seconds"].items():
        busy = res["cpu_seconds"][k] / v if v > 0.05 else 0.0
        print(f"{k:24s}{v:10.1f}{v / total:8.0%}{busy:12.2f}{res['peak_rss_mb'][k]:16.0f}")
    print("reconstruct, CPU seconds in the workers:")
    for m, v in res["metrics"].items():
        if m.startswith("timings_s.reconstruct_method."):
            print(f"  {m.rsplit('.', 1)[1]:22s}{v:10.1f}")


def _peak(res: dict) -> float:
    """The largest memory of all processes at once: this process's peak (ru_maxrss) and,
    while the workers run, the largest sum of this process's and their proportional set sizes
    (shared libraries counted once)."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return max(own, res["peak_rss_workers_mb"].get("all_at_once", 0.0))


def _size_mb(folder: Path) -> float:
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()) / 2 ** 20


def _dataset_size(dataset: Path) -> None:
    import json
    n = len(json.loads((dataset / "truth" / "truth.json").read_text())["expression_order"])
    frames, truth = _size_mb(dataset / "frames"), _size_mb(dataset / "truth")
    print(f"dataset: {frames + truth:.0f} MB for {n} expressions = {(frames + truth) / n:.1f} MB "
          f"each (frames {frames / n:.1f}, truth {truth / n:.1f})")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--preset", default="default")
    p.add_argument("--out", default="runs/bench")
    p.add_argument("--fresh", action="store_true", help="delete --out first (time the capture too)")
    p.add_argument("--no-rerun", action="store_true", help="skip the second run on the same folder")
    a = p.parse_args()
    if a.fresh:
        shutil.rmtree(a.out, ignore_errors=True)
    t0 = time.perf_counter()
    res = run(a.out, RunOptions(preset=a.preset))
    cold = time.perf_counter() - t0
    peak = _peak(res)
    print(f"== first run ({'cold' if a.fresh else 'on an existing folder'}): {cold:.1f} s")
    _stages(res, cold)
    _dataset_size(Path(a.out) / "dataset")
    print(f"peak memory, all processes at once: {peak:.0f} MB")
    cold_verdict = ("met" if cold <= COLD_S else "NOT met") if a.fresh else \
        "not judged: the first run reused a capture (use --fresh)"
    lines = [f"{os.cpu_count()} CPUs; target: cold run <= {COLD_S:.0f} s ({cold_verdict}), "
             f"peak <= {PEAK_MB:.0f} MB ({'met' if peak <= PEAK_MB else 'NOT met'})"]
    if not a.no_rerun:
        t0 = time.perf_counter()
        again = run(a.out, RunOptions(preset=a.preset))
        rerun = time.perf_counter() - t0
        print(f"== run again on the same folder: {rerun:.1f} s")
        _stages(again, rerun)
        lines.append(f"target: run again <= {RERUN_S:.0f} s ({'met' if rerun <= RERUN_S else 'NOT met'})")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
