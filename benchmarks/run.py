"""The main job's budget: `facedetail run` on the default preset in under 10 minutes on 2 cores,
peak memory under 4 GB. Prints each stage's seconds and the peak resident memory at its end.

    python benchmarks/run.py [--preset default] [--out /tmp/fd_bench_run] [--fresh]
"""

import argparse
import os
import resource
import shutil
import time

from validation.run import RunOptions, run


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--preset", default="default")
    p.add_argument("--out", default="/tmp/fd_bench_run")
    p.add_argument("--fresh", action="store_true", help="delete --out first (time the capture too)")
    a = p.parse_args()
    if a.fresh:
        shutil.rmtree(a.out, ignore_errors=True)
    t0 = time.perf_counter()
    res = run(a.out, RunOptions(preset=a.preset))
    total = time.perf_counter() - t0
    print(f"{'stage':32s}{'seconds':>10s}{'peak RSS (MB)':>16s}")
    for k, v in res["seconds"].items():
        print(f"{k:32s}{v:10.1f}{res['peak_rss_mb'][k]:16.0f}")
    print("reconstruct, CPU seconds in the workers:")
    for m, v in res["metrics"].items():
        if m.startswith("timings_s.reconstruct_method."):
            print(f"  {m.rsplit('.', 1)[1]:30s}{v:10.1f}")
    wk = res["peak_rss_workers_mb"]
    for k, v in sorted(wk.items()):
        if k.startswith("worker"):
            print(f"  {k:30s}{'':10s}{v:16.0f}   (its peak)")
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    # the peak of this process (ru_maxrss) and, while the workers run, the largest sum of this
    # process's and the workers' proportional set sizes seen at once (shared libraries once)
    peak = max(own, wk.get("all_at_once", 0.0))
    print(f"{'total':32s}{total:10.1f}{own:16.0f}")
    print(f"peak memory, all processes at once: {peak:.0f} MB = max(this process's peak "
          f"{own:.0f}, the largest sum during reconstruct {wk.get('all_at_once', 0.0):.0f})")
    print(f"{os.cpu_count()} CPUs; target: total <= 600 s ({'met' if total <= 600 else 'NOT met'}), "
          f"peak <= 4096 MB ({'met' if peak <= 4096 else 'NOT met'})")


if __name__ == "__main__":
    main()
