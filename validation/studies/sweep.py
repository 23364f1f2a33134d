"""``facedetail sweep``: rig and lighting studies. For every point of a grid (or N random samples)
of rig parameters: capture (synthetic_capture) -> reconstruct with each method (facedetail) ->
score against the truth (validation), as tasks on Dask (dask.distributed).

Layout of the output folder DIR::

    sweep.json              the sweep: preset, seed, --vary specs, methods, every point with its
                            overrides and keys, and the last run's counts and cluster
    captures/<ckey>/        one dataset per distinct rig config, shared by every method
    captures/<ckey>.json    that capture's validated config, overrides, seed and timing
    recon/<tkey>/           one reconstruction per (capture, method)
    results/<tkey>.json     that task's metrics (status "ok") or its error (status "failed")
    table.csv, table.jsonl  one row per point and method; plots/*.svg; report.html
                            (validation/studies/sweep_report.py)

Keys (16 hex digits of a SHA-256 over canonical JSON): ``ckey`` hashes the validated rig config
(``RigConfig.to_dict()``), the seed, the preset and the head module; ``tkey`` hashes ``ckey``,
the method, its ``ReconParams`` and ``RESULT_VERSION``. A rerun skips every task whose result is
"ok" (and a capture all of whose tasks are done); failed tasks are run again. Two points that
give the same rig config share one capture and one result.

Scheduling: each distinct capture is one Dask task; each method's reconstruction and scoring
is one task that depends on it, so one capture serves every method, and workers render and
reconstruct different points at once. A task that raises is retried ``retries`` times by Dask;
if it still fails, its error is written to its result and the table, and the others go on.
Within a worker process the head is generated once per (seed, resolution) and reused by every
rig. By default the cluster is a LocalCluster of worker processes sized to the cores this
process may use: ``workers`` processes (default: one per core, at most one per pending task),
one task at a time each, with Dr.Jit's, OpenCV's and the BLAS/OpenMP thread pools set to
``cores // workers`` threads, so workers × threads <= cores. ``scheduler="tcp://HOST:PORT"``
uses an existing cluster (DIR must then be on a filesystem every worker sees; thread pools are
set only when ``drjit_threads`` is given); ``scheduler="inprocess"`` runs the same tasks one
after another in this process (no Dask), as the benchmark's baseline.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import json
import logging
import os
import shutil
import socket
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from distributed import WorkerPlugin

from facedetail.errors import FaceDetailError, InputError
from facedetail.formats.atomic import folder_lock, write_json
from facedetail.formats.capture_format import is_complete
from facedetail.progress import progress
from validation.studies import sweep_params as sp

RESULT_VERSION = 1
DEFAULT_HEADS = "synthetic_capture.head"
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

#: (dataset_dir, method, recon_dir) -> flat {metric name: number}
Evaluator = Callable[[str, str, str], dict]


@dataclass(frozen=True)
class SweepOptions:
    preset: str = "default"
    seed: int = 0
    methods: tuple[str, ...] = ()      # default: every registered normal-recovery method
    samples: int | None = None         # N random points instead of the grid
    sample_seed: int = 0
    scheduler: str | None = None       # None: LocalCluster; "tcp://HOST:PORT"; "inprocess"
    workers: int | None = None         # LocalCluster worker processes (default: sized to cores)
    drjit_threads: int | None = None   # threads per worker (default: cores // workers)
    retries: int = 1                   # Dask retries of a failed task
    heads: str = DEFAULT_HEADS         # module of the head generator (make_head, PRESETS)
    evaluator: Evaluator | None = None  # default: reconstruct_and_score


@dataclass(frozen=True)
class Point:
    index: int
    values: dict          # parameter path -> value, as varied
    overrides: dict       # the rig-config overrides (TOML layout)
    capture_key: str


@dataclass(frozen=True)
class Task:
    key: str
    capture_key: str
    method: str


@dataclass
class SweepPlan:
    out: Path
    opts: SweepOptions
    axes: list
    points: list[Point]
    methods: list[str]
    captures: dict        # ckey -> {"config", "overrides", "point"}
    tasks: dict           # tkey -> Task, in point order

    def capture_dir(self, ckey: str) -> Path:
        return self.out / "captures" / ckey

    def recon_dir(self, tkey: str) -> Path:
        return self.out / "recon" / tkey

    def result_path(self, tkey: str) -> Path:
        return self.out / "results" / f"{tkey}.json"

    def task_key(self, point: Point, method: str) -> str:
        return self._keys[(point.capture_key, method)]

    @functools.cached_property
    def _keys(self) -> dict:
        return {(t.capture_key, t.method): t.key for t in self.tasks.values()}

    def to_json(self) -> dict:
        return {"preset": self.opts.preset, "seed": self.opts.seed,
                "samples": self.opts.samples, "sample_seed": self.opts.sample_seed,
                "heads": self.opts.heads, "vary": [a.spec for a in self.axes],
                "parameters": [a.path for a in self.axes], "methods": self.methods,
                "points": [{"index": p.index, "values": p.values, "overrides": p.overrides,
                            "capture_key": p.capture_key,
                            "task_keys": {m: self.task_key(p, m) for m in self.methods}}
                           for p in self.points]}


@dataclass
class SweepRun:
    plan: SweepPlan
    rows: list[dict]
    counts: dict          # tasks, cached, ran, ok, failed
    seconds: float
    cluster: dict
    files: dict = field(default_factory=dict)


def digest(obj) -> str:
    """16 hex digits of SHA-256 over canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


# --------------------------------------------------------------------------------------------
# Planning: everything is checked here, before anything is written or run


def _heads_module(name: str):
    try:
        mod = importlib.import_module(name)
    except ImportError as exc:
        raise FaceDetailError(f"the head generator ({name}) is not available ({exc})") from None
    if not all(hasattr(mod, a) for a in ("make_head", "PRESETS")):
        raise FaceDetailError(f"the head generator ({name}) is incomplete: it has no make_head "
                              "or PRESETS")
    return mod


def _methods(requested) -> list[str]:
    from facedetail.acquisition.normal_methods import NORMAL_METHODS

    methods = list(requested or NORMAL_METHODS)
    for m in methods:
        if m not in NORMAL_METHODS:
            raise InputError(None, "--method", f"expected one of {', '.join(NORMAL_METHODS)}, "
                                               f"got {m!r}")
    if len(set(methods)) != len(methods):
        raise InputError(None, "--method", f"a method is named twice: {methods}")
    return methods


def _recon_params(method: str) -> dict:
    from facedetail.acquisition.reconstruct import ReconParams

    return asdict(ReconParams(method=method))


def plan_sweep(out, vary: list[str], opts: SweepOptions) -> SweepPlan:
    """Parse and check the sweep; validate every point's rig config (load_config through
    plan_capture). Raises InputError / FaceDetailError; writes nothing."""
    from synthetic_capture.capture import plan_capture

    for name in ("retries", "seed", "sample_seed"):
        v = getattr(opts, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise InputError(None, f"--{name.replace('_', '-')}", f"expected an integer >= 0, "
                                                                  f"got {v!r}")
    for name in ("workers", "drjit_threads"):
        v = getattr(opts, name)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise InputError(None, f"--{name.replace('_', '-')}", f"expected an integer >= 1, "
                                                                  f"got {v!r}")
    _check_scheduler(opts)
    if opts.scheduler is None:
        local_sizing(opts, 1)
    axes = [sp.parse_vary(s, opts.preset) for s in vary]
    sp.check_axes(axes, opts.samples)
    values = (sp.grid_points(axes) if opts.samples is None else
              sp.sample_points(axes, opts.samples, np.random.default_rng(opts.sample_seed)))
    methods = _methods(opts.methods)
    heads = _heads_module(opts.heads)
    points, captures, tasks = [], {}, {}
    for i, v in enumerate(values):
        ov = sp.point_overrides(v, opts.preset)
        try:
            plan, _ = plan_capture(opts.preset, None, opts.seed, ov, heads)
        except InputError as err:
            raise InputError(f"--vary point {i} ({sp.describe(v)})", err.field,
                             err.message) from None
        config = plan.cfg.to_dict()
        ckey = digest({"config": config, "seed": opts.seed, "preset": opts.preset,
                       "heads": opts.heads})
        captures.setdefault(ckey, {"config": config, "overrides": ov, "point": i})
        points.append(Point(i, v, ov, ckey))
        for m in methods:
            tkey = digest({"capture": ckey, "method": m, "recon": _recon_params(m),
                           "version": RESULT_VERSION})
            tasks.setdefault(tkey, Task(tkey, ckey, m))
    return SweepPlan(Path(out).absolute(), opts, axes, points, methods, captures, tasks)


def _check_scheduler(opts: SweepOptions) -> None:
    s = opts.scheduler
    if s is None or s == "inprocess":
        return
    if not isinstance(s, str) or not s.startswith("tcp://") or ":" not in s[6:]:
        raise InputError(None, "--scheduler", f"expected tcp://HOST:PORT (or inprocess), "
                                              f"got {s!r}")
    if opts.workers is not None:
        raise InputError(None, "--workers", "sizes the LocalCluster; an existing cluster "
                                            "(--scheduler) keeps its own workers")


# --------------------------------------------------------------------------------------------
# Tasks (run on the workers; plain functions of plain data)


class _CachedHeads:
    """The head module with ``make_head`` memoised, so one worker builds each head once."""

    def __init__(self, module):
        self._module = module
        self.__name__ = module.__name__
        self.make_head = functools.lru_cache(maxsize=2)(module.make_head)

    def __getattr__(self, name):
        return getattr(self._module, name)


@functools.cache
def _worker_heads(name: str) -> _CachedHeads:
    return _CachedHeads(_heads_module(name))


class SweepTaskError(FaceDetailError):
    """A task of the sweep failed; the message names the stage and the cause."""


def capture_task(spec: dict) -> dict:
    """Render one rig's dataset into ``spec["dir"]`` unless it is complete; returns its info.

    spec : {"dir", "key", "preset", "seed", "overrides", "heads", "info_path", "config"}."""
    from synthetic_capture.capture import STATE_DIR, run_capture

    out = Path(spec["dir"])
    t0 = time.perf_counter()
    rendered = False
    try:
        if not is_complete(out):
            if out.exists() and not (out / STATE_DIR / "run.json").is_file():
                shutil.rmtree(out)  # a capture that died before it started: start afresh
            run_capture(out, preset=spec["preset"], seed=spec["seed"], resume=out.exists(),
                        overrides=spec["overrides"], heads=_worker_heads(spec["heads"]))
            rendered = True
    except Exception as exc:
        raise SweepTaskError(f"capture failed: {type(exc).__name__}: {exc}") from exc
    info = {"key": spec["key"], "dir": str(out), "rendered": rendered,
            "seconds": time.perf_counter() - t0, "worker": _worker_name()}
    if rendered or not Path(spec["info_path"]).is_file():
        write_json(spec["info_path"], {**info, "config": spec["config"],
                                       "overrides": spec["overrides"], "seed": spec["seed"],
                                       "preset": spec["preset"]})
    return info


def method_task(capture: dict, spec: dict, evaluator: Evaluator | None) -> dict:
    """Reconstruct and score one method on one capture; write and return its result record.

    spec : {"key", "capture_key", "method", "recon_dir", "result_path"}."""
    t0 = time.perf_counter()
    try:
        metrics = (evaluator or reconstruct_and_score)(capture["dir"], spec["method"],
                                                       spec["recon_dir"])
        metrics = {str(k): float(v) for k, v in metrics.items()}
        record = {"version": RESULT_VERSION, "key": spec["key"],
                  "capture_key": spec["capture_key"], "method": spec["method"], "status": "ok",
                  "metrics": metrics, "seconds": time.perf_counter() - t0,
                  "worker": _worker_name()}
        write_json(spec["result_path"], record)
    except Exception as exc:
        raise SweepTaskError(f"{spec['method']} failed: {type(exc).__name__}: {exc}") from exc
    return record


def reconstruct_and_score(dataset: str, method: str, recon_dir: str) -> dict:
    """The default evaluator: facedetail's reconstruction with ``method`` (reused if complete),
    scored with validation.scoring.score.Scorer on the groups the sweep's table shows (markers,
    geometry, center-view normals, UV-space NDMs). Returns the flat metrics."""
    from facedetail.acquisition.reconstruct import ReconParams, reconstruct
    from facedetail.formats.recon_format import COMPLETE_FILE, Reconstruction
    from validation.report.report_json import flatten
    from validation.scoring.score import Scorer

    scorer = Scorer.open(dataset)
    if not (Path(recon_dir) / COMPLETE_FILE).is_file():
        reconstruct(scorer.capture, ReconParams(method=method), recon_dir)
    recon = Reconstruction(recon_dir)
    ndm, _ = scorer.ndm_uv(recon, scorer.generic_uv_markers)
    return flatten({"markers": scorer.markers(recon),
                    "geometry": scorer.geometry(recon, scorer.face_vertices),
                    "normals": {method: scorer.normals(recon)}, "ndm_uv": {method: ndm}})


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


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
    import cv2
    import drjit

    return {"drjit": int(drjit.thread_count()), "cv2": int(cv2.getNumThreads()),
            **{k: os.environ.get(k) for k in THREAD_ENV}}


def local_sizing(opts: SweepOptions, n_tasks: int) -> tuple[int, int, int]:
    """(cores, worker processes, threads per worker) of the LocalCluster: by default
    cores // threads workers (threads default 1; at most one worker per task) and
    cores // workers threads each; workers × threads must not exceed the cores."""
    cores = available_cores()
    workers = opts.workers or min(max(1, cores // (opts.drjit_threads or 1)), max(1, n_tasks))
    threads = opts.drjit_threads or max(1, cores // workers)
    if workers * threads > cores:
        raise InputError(None, "--workers" if opts.workers else "--drjit-threads",
                         f"{workers} workers x {threads} threads exceed the {cores} cores "
                         "available")
    return cores, workers, threads


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


# --------------------------------------------------------------------------------------------
# Running


def run_sweep(out, vary: list[str], opts: SweepOptions) -> SweepRun:
    """Plan (all checks first), run what is not done yet, and write the table, plots and page."""
    from validation.studies.sweep_report import table_rows, write_sweep_report

    t0 = time.perf_counter()
    plan = plan_sweep(out, vary, opts)
    out = plan.out
    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out):
        write_json(out / "sweep.json", plan.to_json())
        todo = [t for t in plan.tasks.values() if not _done(plan, t)]
        cluster: dict = {"scheduler": opts.scheduler or "LocalCluster"}
        bar = progress(None, desc="sweep", total=len(plan.tasks), unit="task")
        bar.update(len(plan.tasks) - len(todo))
        try:
            if todo:
                groups: dict[str, list[Task]] = {}
                for t in todo:
                    groups.setdefault(t.capture_key, []).append(t)
                run = _run_inprocess if opts.scheduler == "inprocess" else _run_dask
                cluster = run(plan, groups, bar)
        finally:
            bar.close()
        records = {k: _read_record(plan.result_path(k)) for k in plan.tasks}
        rows = table_rows(plan, records)
        failed = sum(r["status"] != "ok" for r in records.values())
        counts = {"tasks": len(plan.tasks), "cached": len(plan.tasks) - len(todo),
                  "ran": len(todo), "ok": len(plan.tasks) - failed, "failed": failed,
                  "points": len(plan.points), "captures": len(plan.captures)}
        seconds = time.perf_counter() - t0
        write_json(out / "sweep.json", {**plan.to_json(), "last_run": {
            "counts": counts, "seconds": round(seconds, 3), "cluster": cluster}})
        files = write_sweep_report(plan, rows, counts, cluster)
    return SweepRun(plan, rows, counts, seconds, cluster, files)


def _done(plan: SweepPlan, task: Task) -> bool:
    rec = _read_record(plan.result_path(task.key))
    return rec["status"] == "ok" and rec.get("version") == RESULT_VERSION


def _read_record(path: Path) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {"status": "missing", "error": "not run"}
    except (json.JSONDecodeError, UnicodeDecodeError):
        return {"status": "missing", "error": f"unreadable result {path.name}"}


def _capture_spec(plan: SweepPlan, ckey: str) -> dict:
    c = plan.captures[ckey]
    return {"dir": str(plan.capture_dir(ckey)), "key": ckey, "preset": plan.opts.preset,
            "seed": plan.opts.seed, "overrides": c["overrides"], "heads": plan.opts.heads,
            "config": c["config"], "info_path": str(plan.capture_dir(ckey)) + ".json"}


def _method_spec(plan: SweepPlan, t: Task) -> dict:
    return {"key": t.key, "capture_key": t.capture_key, "method": t.method,
            "recon_dir": str(plan.recon_dir(t.key)), "result_path": str(plan.result_path(t.key))}


def _record_failure(plan: SweepPlan, t: Task, exc: BaseException, tb=None) -> None:
    lines = traceback.format_tb(tb)[-3:] if tb is not None else []
    write_json(plan.result_path(t.key), {
        "version": RESULT_VERSION, "key": t.key, "capture_key": t.capture_key,
        "method": t.method, "status": "failed", "error": str(exc) or type(exc).__name__,
        "traceback": "".join(lines)})


def _run_inprocess(plan: SweepPlan, groups: dict, bar) -> dict:
    """The same tasks, one after another in this process (retries as on Dask)."""
    def attempt(fn, *args):
        for i in range(plan.opts.retries + 1):
            try:
                return fn(*args)
            except Exception:
                if i == plan.opts.retries:
                    raise

    for ckey, tasks in groups.items():
        try:
            cap = attempt(capture_task, _capture_spec(plan, ckey))
        except Exception as exc:
            for t in tasks:
                _record_failure(plan, t, exc, exc.__traceback__)
                bar.update(1)
            continue
        for t in tasks:
            try:
                attempt(method_task, cap, _method_spec(plan, t), plan.opts.evaluator)
            except Exception as exc:
                _record_failure(plan, t, exc, exc.__traceback__)
            bar.update(1)
    return {"scheduler": "inprocess", "workers": 1, "pid": os.getpid(), **thread_report()}


def _run_dask(plan: SweepPlan, groups: dict, bar) -> dict:
    from distributed import as_completed

    tag = digest(str(plan.out))[:8]  # Dask keys are per cluster: keep two folders' tasks apart
    with _client(plan.opts, sum(len(g) for g in groups.values())) as (client, info):
        t_tasks = time.perf_counter()
        futures = {}
        for ckey, tasks in groups.items():
            cf = client.submit(capture_task, _capture_spec(plan, ckey),
                               key=f"sweep-capture-{ckey}-{tag}", retries=plan.opts.retries)
            for t in tasks:
                f = client.submit(method_task, cf, _method_spec(plan, t), plan.opts.evaluator,
                                  key=f"sweep-method-{t.key}-{tag}", retries=plan.opts.retries)
                futures[f] = t
        for f in as_completed(list(futures)):
            if f.status == "error":
                _record_failure(plan, futures[f], f.exception(), f.traceback())
            elif f.status != "finished":
                _record_failure(plan, futures[f], FaceDetailError(f"the task was {f.status}"))
            bar.update(1)
            f.release()
        info["tasks_s"] = round(time.perf_counter() - t_tasks, 3)
        t_close = time.perf_counter()
    info["close_s"] = round(time.perf_counter() - t_close, 3)
    return info


@contextlib.contextmanager
def _client(opts: SweepOptions, n_tasks: int):
    """A dask.distributed Client: on the existing scheduler, or on a LocalCluster sized to the
    machine. Yields (client, info about the workers and their thread pools)."""
    import dask
    from distributed import Client, LocalCluster

    if opts.scheduler:
        try:
            client = Client(opts.scheduler, timeout="20s")
        except OSError as exc:
            raise FaceDetailError(f"--scheduler {opts.scheduler}: cannot connect ({exc})") from None
        with client:
            info = {"scheduler": opts.scheduler}
            if opts.drjit_threads:
                client.register_plugin(ThreadLimits(opts.drjit_threads))
            info["workers"] = len(client.scheduler_info()["workers"])
            if not info["workers"]:
                raise FaceDetailError(f"--scheduler {opts.scheduler}: the cluster has no workers")
            info["threads"] = client.run(thread_report)
            yield client, info
        return
    cores, workers, threads = local_sizing(opts, n_tasks)
    env = {**{k: str(threads) for k in THREAD_ENV}, "FACEDETAIL_QUIET": "1"}
    t0 = time.perf_counter()
    # Dask sets MALLOC_TRIM_THRESHOLD_=65536 in its workers; setting it turns off glibc's
    # adaptive mmap threshold, so every array over 128 KiB is mapped and unmapped afresh: 18x
    # the page faults of one process and ~20% more CPU time on the tiny sweep. Left unset here.
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}), \
            LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                         dashboard_address=":0", silence_logs=logging.CRITICAL,
                         env=env) as cluster, \
            Client(cluster) as client:
        client.register_plugin(ThreadLimits(threads))
        info = {"scheduler": "LocalCluster", "cores": cores, "workers": workers,
                "threads_per_worker": threads, "threads": client.run(thread_report),
                "start_s": round(time.perf_counter() - t0, 3)}
        yield client, info


__all__ = ["SweepOptions", "SweepPlan", "SweepRun", "Point", "Task", "plan_sweep", "run_sweep",
           "capture_task", "method_task", "reconstruct_and_score", "ThreadLimits",
           "apply_thread_limits", "available_cores", "digest", "RESULT_VERSION"]
