"""``facedetail sweep``: rig and lighting studies. For every point of a grid (or N random samples)
of rig parameters: capture (synthetic_capture) -> reconstruct with each method (facedetail) ->
score against the truth (validation), as tasks on Dask (dask.distributed).

This module runs the sweep: ``run_sweep`` plans it (validation/studies/sweep_plan.py: the
options, the points × methods, their keys, the layout of the output folder and what of it is
already done), runs what is not done on the cluster (validation/studies/sweep_cluster.py: which
cluster, its workers and their thread pools) and writes the table, plots and page
(validation/studies/sweep_report.py).

Scheduling: each distinct capture is one Dask task; each method's reconstruction and scoring
is one task that depends on it, so one capture serves every method, and workers render and
reconstruct different points at once. A task that raises is retried ``retries`` times by Dask;
if it still fails, its error is written to its result and the table, and the others go on.
Within a worker process the head is generated once per (seed, resolution) and reused by every
rig. By default the cluster is a LocalCluster of worker processes sized to the cores this
process may use, one task at a time each; ``scheduler="tcp://HOST:PORT"`` uses an existing
cluster (DIR must then be on a filesystem every worker sees); ``scheduler="inprocess"`` runs
the same tasks one after another in this process (no Dask), as the benchmark's baseline.
"""

from __future__ import annotations

import functools
import os
import shutil
import socket
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from facedetail.errors import FaceDetailError
from facedetail.formats.atomic import folder_lock, write_json
from facedetail.formats.capture_format import is_complete
from facedetail.progress import progress
from validation.studies.sweep_cluster import (
    ThreadLimits,
    apply_thread_limits,
    available_cores,
    open_client,
    thread_report,
)
from validation.studies.sweep_plan import (
    RESULT_VERSION,
    Evaluator,
    Point,
    SweepOptions,
    SweepPlan,
    Task,
    build_plan,
    digest,
    pending_tasks,
    read_records,
)


@dataclass
class SweepRun:
    plan: SweepPlan
    rows: list[dict]
    counts: dict          # tasks, cached, ran, ok, failed
    seconds: float
    cluster: dict
    files: dict = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# Planning: everything is checked here, before anything is written or run


def _heads_module(name: str):
    from synthetic_capture.capture import (
        head_generator,  # the one loader and its error line
    )

    return head_generator(name)


def plan_sweep(out, vary: list[str], opts: SweepOptions) -> SweepPlan:
    """Parse and check the sweep; validate every point's rig config (load_config through
    plan_capture). Raises InputError / FaceDetailError; writes nothing. (sweep_plan.build_plan
    with this module's head-package loader.)"""
    return build_plan(out, vary, opts, _heads_module)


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
        groups = pending_tasks(plan)
        n_todo = sum(len(g) for g in groups.values())
        cluster: dict = {"scheduler": opts.scheduler or "LocalCluster"}
        bar = progress(None, desc="sweep", total=len(plan.tasks), unit="task")
        bar.update(len(plan.tasks) - n_todo)
        try:
            if groups:
                run = _run_inprocess if opts.scheduler == "inprocess" else _run_dask
                cluster = run(plan, groups, bar)
        finally:
            bar.close()
        records = read_records(plan)
        rows = table_rows(plan, records)
        failed = sum(r["status"] != "ok" for r in records.values())
        counts = {"tasks": len(plan.tasks), "cached": len(plan.tasks) - n_todo,
                  "ran": n_todo, "ok": len(plan.tasks) - failed, "failed": failed,
                  "points": len(plan.points), "captures": len(plan.captures)}
        seconds = time.perf_counter() - t0
        write_json(out / "sweep.json", {**plan.to_json(), "last_run": {
            "counts": counts, "seconds": round(seconds, 3), "cluster": cluster}})
        files = write_sweep_report(plan, rows, counts, cluster)
    return SweepRun(plan, rows, counts, seconds, cluster, files)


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
    with open_client(plan.opts.scheduler, plan.opts.workers, plan.opts.drjit_threads,
                     sum(len(g) for g in groups.values())) as (client, info):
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


__all__ = ["SweepOptions", "SweepPlan", "SweepRun", "Point", "Task", "plan_sweep", "run_sweep",
           "capture_task", "method_task", "reconstruct_and_score", "ThreadLimits",
           "apply_thread_limits", "available_cores", "digest", "RESULT_VERSION"]
