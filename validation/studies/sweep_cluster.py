"""The Dask cluster of ``facedetail sweep``: which cluster, how many workers, how many threads
each, and the thread pools set in every worker.

By default the cluster is a LocalCluster of worker processes sized to the cores this process
may use (``available_cores``): ``workers`` processes (default: ``cores // threads``, at most one
per pending task), one task at a time each, with Dr.Jit's, OpenCV's and the BLAS/OpenMP thread
pools set to ``threads`` (default: ``cores // workers``), so workers × threads <= cores; a
request that exceeds the cores is refused. ``scheduler="tcp://HOST:PORT"`` uses an existing
cluster, which keeps its own workers (thread pools are set only when ``threads`` is given).

The bound this sizing puts on the speed-up: the cluster runs at most ``cores`` threads at once,
so against a serial run that keeps ``busy`` cores busy on average (CPU s / wall s, its render and
scoring threads) its wall time is at best ``busy / cores`` of the serial one. On 2 cores the
serial baseline of benchmarks/sweep.py keeps 1.55 busy, so 0.78 is the best the cluster can
reach against that benchmark's 0.7 target (README).
"""

from __future__ import annotations

import contextlib
import logging
import os
import time

from distributed import WorkerPlugin

from facedetail.errors import FaceDetailError, InputError

#: the environment variables of the BLAS/OpenMP thread pools, set to the threads per worker
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity; the CPU count off Linux)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def local_sizing(cores: int, workers: int | None, threads: int | None,
                 n_tasks: int) -> tuple[int, int]:
    """(worker processes, threads per worker) of a LocalCluster on ``cores`` cores.

    workers : requested worker processes, or None: ``cores // threads`` (threads default 1),
              at most one per task of the ``n_tasks`` pending (and at least 1).
    threads : requested threads per worker, or None: ``cores // workers`` (at least 1).
    Raises InputError (naming --workers when workers was requested, else --drjit-threads) when
    workers × threads exceed the cores."""
    n_workers = workers or min(max(1, cores // (threads or 1)), max(1, n_tasks))
    n_threads = threads or max(1, cores // n_workers)
    if n_workers * n_threads > cores:
        raise InputError(None, "--workers" if workers else "--drjit-threads",
                         f"{n_workers} workers x {n_threads} threads exceed the {cores} cores "
                         "available")
    return n_workers, n_threads


def check_cluster(scheduler: str | None, workers: int | None, threads: int | None) -> None:
    """Refuse a cluster that cannot be had: a scheduler address that is not tcp://HOST:PORT
    (or "inprocess"), --workers with an existing cluster, or a LocalCluster (scheduler None)
    whose workers × threads exceed the cores. Raises InputError."""
    if scheduler is not None and scheduler != "inprocess":
        if not isinstance(scheduler, str) or not scheduler.startswith("tcp://") \
                or ":" not in scheduler[6:]:
            raise InputError(None, "--scheduler", f"expected tcp://HOST:PORT (or inprocess), "
                                                  f"got {scheduler!r}")
        if workers is not None:
            raise InputError(None, "--workers", "sizes the LocalCluster; an existing cluster "
                                                "(--scheduler) keeps its own workers")
    if scheduler is None:
        local_sizing(available_cores(), workers, threads, 1)


# --------------------------------------------------------------------------------------------
# Thread pools


class ThreadLimits(WorkerPlugin):
    """Dask worker plugin: Dr.Jit's, OpenCV's and the BLAS/OpenMP pools to ``threads``."""

    name = "facedetail-thread-limits"

    def __init__(self, threads: int):
        self.threads = int(threads)

    def setup(self, worker=None):
        apply_thread_limits(self.threads)

    def teardown(self, worker=None):
        pass


def apply_thread_limits(threads: int) -> dict:
    """Set this process's thread pools to ``threads``; returns what they report."""
    import cv2
    import drjit

    for k in THREAD_ENV:
        os.environ[k] = str(threads)
    drjit.set_thread_count(threads)
    cv2.setNumThreads(threads)
    return thread_report()


def thread_report() -> dict:
    """This process's thread pools: {"drjit": n, "cv2": n, <THREAD_ENV name>: str or None}."""
    import cv2
    import drjit

    return {"drjit": int(drjit.thread_count()), "cv2": int(cv2.getNumThreads()),
            **{k: os.environ.get(k) for k in THREAD_ENV}}


# --------------------------------------------------------------------------------------------
# The client


@contextlib.contextmanager
def open_client(scheduler: str | None, workers: int | None, threads: int | None,
                n_tasks: int):
    """A dask.distributed Client: on the existing ``scheduler`` (tcp://HOST:PORT), or (None) on
    a LocalCluster sized by ``local_sizing`` for ``n_tasks`` pending tasks. Yields (client, info
    about the workers and their thread pools)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise FaceDetailError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        with client:
            info = {"scheduler": scheduler}
            if threads:
                client.register_plugin(ThreadLimits(threads))
            info["workers"] = len(client.scheduler_info()["workers"])
            if not info["workers"]:
                raise FaceDetailError(f"--scheduler {scheduler}: the cluster has no workers")
            info["threads"] = client.run(thread_report)
            yield client, info
        return
    cores = available_cores()
    n_workers, n_threads = local_sizing(cores, workers, threads, n_tasks)
    env = {**{k: str(n_threads) for k in THREAD_ENV}, "FACEDETAIL_QUIET": "1"}
    t0 = time.perf_counter()
    # Dask sets MALLOC_TRIM_THRESHOLD_=65536 in its workers; setting it turns off glibc's
    # adaptive mmap threshold, so every array over 128 KiB is mapped and unmapped afresh: 18x
    # the page faults of one process and ~20% more CPU time on the tiny sweep. Left unset here.
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}), \
            LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                         dashboard_address=":0", silence_logs=logging.CRITICAL,
                         env=env) as cluster, \
            Client(cluster) as client:
        client.register_plugin(ThreadLimits(n_threads))
        info = {"scheduler": "LocalCluster", "cores": cores, "workers": n_workers,
                "threads_per_worker": n_threads, "threads": client.run(thread_report),
                "start_s": round(time.perf_counter() - t0, 3)}
        yield client, info


__all__ = ["THREAD_ENV", "available_cores", "local_sizing", "check_cluster", "ThreadLimits",
           "apply_thread_limits", "thread_report", "open_client"]
