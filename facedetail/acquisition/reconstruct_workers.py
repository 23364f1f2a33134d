"""Several normal methods over one capture in parallel worker processes.

The expressions are dealt out to the workers (every worker also computes the neutral, which
every NDM needs; the first writes it). Each worker runs ``reconstruct_into`` on its share, so
an expression's markers, coarse head and view maps are computed once for all the methods, and
writes each method's files straight into that method's staging folder; the parent assembles
each reconstruction.json and replaces the RECON folders whole when every worker has succeeded.
Workers are fresh ``python -m facedetail.acquisition.reconstruct_workers`` processes with one
thread each (no state shared with the parent); each reports a finished expression as one JSON
line on its stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import queue
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, replace
from pathlib import Path

from facedetail.acquisition.reconstruct import (
    ReconParams,
    expression_order,
    make_reconstructor,
    recon_doc,
    reconstruct_into,
)
from facedetail.errors import FaceDetailError
from facedetail.formats.capture_format import read_capture
from facedetail.formats.recon_format import staged_folder, write_reconstruction_json
from facedetail.progress import progress

ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "OPENCV_FOR_THREADS_NUM")
PSS_EVERY_S = 1.0    # how often the workers' memory is summed while they run


def rss_mb(pid: int, field: str = "VmHWM") -> float:
    """A live process's memory, MB: its peak resident size so far (``VmHWM``) or its current one
    (``VmRSS``) from /proc/PID/status, or its proportional share (``Pss``, shared pages split
    between the processes that map them) from /proc/PID/smaps_rollup; 0 if unknown (not Linux,
    or the process is gone)."""
    path = Path(f"/proc/{pid}/{'smaps_rollup' if field == 'Pss' else 'status'}")
    try:
        for line in path.read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def deal(capture, params: ReconParams, workers: int) -> list[list[str]]:
    """The expressions each worker writes: the neutral to the first, the rest in turn."""
    order = expression_order(capture, params)
    shares = [order[1 + k::workers] for k in range(workers)]
    shares[0].insert(0, order[0])
    return [s for s in shares if s]


def reconstruct_methods(dataset: str | Path, params: list[ReconParams], outs: list[Path],
                        workers: int = 0, peak_mb: dict | None = None,
                        reconstructor: str | None = None) -> dict:
    """Reconstruct ``dataset`` with each of ``params`` (differing only in the method) into
    ``outs`` (one RECON folder each), in ``workers`` processes (0: one per core; 1: in this
    process). A progress bar runs over the expressions. ``peak_mb`` receives, in MB, each
    worker's peak resident memory (``worker<k>``: its VmHWM) and the largest sum of this
    process's and the workers' memory seen at once (``all_at_once``: their proportional set
    sizes, so that the libraries every process maps count once; polled at 5 Hz). Returns
    {method: reconstruction.json doc}; a failed worker raises FaceDetailError with its error
    line and leaves no RECON folder changed. ``reconstructor``: a factory of the
    Reconstructor to run ("module:callable", see reconstruct.make_reconstructor)."""
    capture = read_capture(dataset)
    workers = max(1, workers or os.cpu_count() or 1)
    shares = deal(capture, params[0], workers)
    t0 = time.perf_counter()
    entries: list[dict] = [{} for _ in params]
    with contextlib.ExitStack() as stack:
        stages = [stack.enter_context(staged_folder(o)) for o in outs]
        total = sum(len(s) for s in shares)
        with progress(desc="reconstruct", total=total, unit="expr") as bar:
            if len(shares) == 1:
                rec = make_reconstructor(capture, params[0], reconstructor)
                entries = reconstruct_into(capture, params, stages, show_progress=False,
                                           on_expression=lambda e, d: bar.update(1),
                                           reconstructor=rec)
            else:
                for e, done in _run_workers(dataset, params, stages, shares, peak_mb,
                                            reconstructor):
                    for k, p in enumerate(params):
                        entries[k][e] = done[p.method]
                    bar.update(1)
        docs = {}
        for k, p in enumerate(params):
            docs[p.method] = recon_doc(capture, p, entries[k], time.perf_counter() - t0)
            write_reconstruction_json(stages[k], docs[p.method])
    return docs


def _run_workers(dataset, params, stages, shares, peak_mb, reconstructor=None):
    """Start one worker per share; yield (expression, {method: entry}) as they finish."""
    env = dict(os.environ, FACEDETAIL_QUIET="1", **{k: "1" for k in ONE_THREAD})
    spec = {"params": [asdict(p) for p in params], "stages": [str(s) for s in stages],
            "reconstructor": reconstructor}
    lines: queue.Queue = queue.Queue()
    procs = []
    with tempfile.TemporaryDirectory(prefix="facedetail-workers-") as tmp:
        try:
            for k, share in enumerate(shares):
                err = open(Path(tmp) / f"stderr{k}", "w+")
                cmd = [sys.executable, "-m", "facedetail.acquisition.reconstruct_workers",
                       str(dataset), json.dumps({**spec, "expressions": share})]
                p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=err,
                                     text=True)
                procs.append((p, err, share))
                threading.Thread(target=_pump, args=(p.stdout, lines), daemon=True).start()
            running = set(range(len(procs)))
            next_pss = 0.0
            while running:
                try:
                    line = lines.get(timeout=0.2)
                except queue.Empty:
                    line = None
                if line:
                    msg = json.loads(line)
                    yield msg["expression"], msg["entries"]
                if peak_mb is not None:
                    for k in running:     # each worker's own peak: the kernel's, exact
                        peak_mb[f"worker{k}"] = max(peak_mb.get(f"worker{k}", 0.0),
                                                    rss_mb(procs[k][0].pid))
                if peak_mb is not None and time.perf_counter() >= next_pss:
                    # all at once, the libraries they all map counted once; reading
                    # smaps_rollup costs ~5 ms a process, so at most once a second
                    next_pss = time.perf_counter() + PSS_EVERY_S
                    now = rss_mb(os.getpid(), "Pss") + sum(rss_mb(procs[k][0].pid, "Pss")
                                                           for k in running)
                    peak_mb["all_at_once"] = max(peak_mb.get("all_at_once", 0.0), now)
                for k in list(running):
                    p, err, share = procs[k]
                    if p.poll() is None:
                        continue
                    if p.returncode != 0:
                        err.seek(0)
                        text = err.read().strip()
                        raise FaceDetailError(
                            f"reconstruct worker {k + 1} of {len(procs)} ({len(share)} "
                            f"expressions) failed (exit {p.returncode}): "
                            f"{text.splitlines()[-1] if text else ''}")
                    running.discard(k)
            while not lines.empty():      # lines a worker wrote just before it exited
                msg = json.loads(lines.get())
                yield msg["expression"], msg["entries"]
        finally:  # a failure, an interrupt or an abandoned generator: no worker outlives it
            for p, err, _ in procs:
                if p.poll() is None:
                    p.kill()
                p.wait()
                err.close()


def _pump(stream, lines: queue.Queue) -> None:
    for line in stream:
        if line.strip():
            lines.put(line)


def worker_main(argv: list[str] | None = None) -> int:
    """A worker: ``python -m facedetail.acquisition.reconstruct_workers DATASET SPEC`` (SPEC:
    JSON with params, stages and expressions). Prints one JSON line per finished expression."""
    ap = argparse.ArgumentParser(prog="facedetail.acquisition.reconstruct_workers")
    ap.add_argument("dataset")
    ap.add_argument("spec")
    args = ap.parse_args(argv)
    try:
        import cv2
        cv2.setNumThreads(1)
        spec = json.loads(args.spec)
        params = [replace(ReconParams(), **p) for p in spec["params"]]
        capture = read_capture(args.dataset)

        def report(e, done):
            print(json.dumps({"expression": e, "entries": done}), flush=True)

        rec = make_reconstructor(capture, params[0], spec.get("reconstructor"))
        reconstruct_into(capture, params, [Path(s) for s in spec["stages"]],
                         expressions=spec["expressions"], on_expression=report,
                         reconstructor=rec)
    except FaceDetailError as exc:
        print(f"facedetail reconstruct: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(worker_main())
