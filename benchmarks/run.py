"""The main job's budget (issue #17): `facedetail run` on the default preset, 2 cores —
cold (no dataset yet) in <= 480 s wall and <= 4 GB for all its processes at once, and run again
on the same folder (the capture reused: a method developer's loop) in <= 240 s. Prints each
stage's seconds, its share and the peak resident memory at its end, for both runs, and the
dataset's size on disk per expression (frames and truth apart).

The machine's own speed drifts (a shared 2-core machine: the same code took 566 s and 622 s
twenty minutes apart, the relight stage, renders only, 22 % slower in the second), so the same
fixed work (``_probe``: a sort and a blur, one thread, 0.2 s, best of three) is timed before and
after each run and printed beside it: a slower probe says the machine, not the code, slowed.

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


def _probe() -> float:
    """Seconds of one fixed piece of work (sorting 4M floats, blurring a 2048² image), the best of
    three: the machine's speed at this moment, to read the run's seconds against."""
    import numpy as np
    from scipy.ndimage import gaussian_filter
    rng = np.random.default_rng(0)
    x, img = rng.random(4_000_000), rng.random((2048, 2048), dtype=np.float32)
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        np.sort(x)
        gaussian_filter(img, 4.0)
        best = min(best, time.perf_counter() - t0)
    return best


def _timed_run(out: str, preset: str) -> tuple[dict, float, str]:
    """One run, its wall seconds, and the probe before and after it as a line."""
    before = _probe()
    t0 = time.perf_counter()
    res = run(out, RunOptions(preset=preset))
    seconds = time.perf_counter() - t0
    after = _probe()
    return res, seconds, (f"machine probe (the same work): {before:.3f} s before, "
                          f"{after:.3f} s after")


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
    res, cold, probe = _timed_run(a.out, a.preset)
    peak = _peak(res)
    print(f"== first run ({'cold' if a.fresh else 'on an existing folder'}): {cold:.1f} s; {probe}")
    _stages(res, cold)
    _dataset_size(Path(a.out) / "dataset")
    print(f"peak memory, all processes at once: {peak:.0f} MB")
    cold_verdict = ("met" if cold <= COLD_S else "NOT met") if a.fresh else \
        "not judged: the first run reused a capture (use --fresh)"
    lines = [f"{os.cpu_count()} CPUs; target: cold run <= {COLD_S:.0f} s ({cold_verdict}), "
             f"peak <= {PEAK_MB:.0f} MB ({'met' if peak <= PEAK_MB else 'NOT met'})"]
    if not a.no_rerun:
        again, rerun, probe = _timed_run(a.out, a.preset)
        print(f"== run again on the same folder: {rerun:.1f} s; {probe}")
        _stages(again, rerun)
        lines.append(f"target: run again <= {RERUN_S:.0f} s ({'met' if rerun <= RERUN_S else 'NOT met'})")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
