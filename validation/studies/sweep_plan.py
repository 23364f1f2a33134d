"""The plan of ``facedetail sweep``: its options, its points × methods, their keys, where each
lands in the output folder, and what of it is already done there.

Layout of the output folder DIR::

    sweep.json              the sweep: preset, seed, --vary specs, methods, every point with its
                            overrides and keys, and the last run's counts and cluster
    captures/<ckey>/        one dataset per distinct rig config, shared by every method
    captures/<ckey>.json    that capture's validated config, overrides, seed and timing
    recon/<tkey>/           one reconstruction per (capture, method)
    results/<tkey>.json     that task's metrics (status "ok") or its error (status "failed")
    table.csv, table.jsonl  one row per point and method; plots/*.svg; report.html
                            (validation/studies/sweep_report.py)

Keys (16 hex digits of a SHA-256 over canonical JSON, ``digest``): ``ckey`` hashes the validated
rig config (``RigConfig.to_dict()``), the seed, the preset and the head module; ``tkey`` hashes
``ckey``, the method, its ``ReconParams`` and ``RESULT_VERSION``. Reuse: a rerun skips every
task whose result is "ok" and of this ``RESULT_VERSION`` (and a capture all of whose tasks are
done); failed tasks are run again. Two points that give the same rig config share one capture
and one result; a capture folder already complete on disk is not rendered again.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from facedetail.errors import InputError
from validation.studies import sweep_params as sp
from validation.studies.sweep_cluster import check_cluster

RESULT_VERSION = 1
DEFAULT_HEADS = "synthetic_capture.head"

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


# --------------------------------------------------------------------------------------------
# Keys


def digest(obj) -> str:
    """16 hex digits of SHA-256 over canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def capture_digest(config: dict, opts: SweepOptions) -> str:
    """``ckey`` of a capture: its validated rig config (``RigConfig.to_dict()``) with the
    sweep's seed, preset and head module."""
    return digest({"config": config, "seed": opts.seed, "preset": opts.preset,
                   "heads": opts.heads})


def task_digest(ckey: str, method: str) -> str:
    """``tkey`` of a task: its capture's key, the method, its ``ReconParams`` and
    ``RESULT_VERSION``."""
    return digest({"capture": ckey, "method": method, "recon": _recon_params(method),
                   "version": RESULT_VERSION})


def _recon_params(method: str) -> dict:
    from facedetail.acquisition.reconstruct import ReconParams

    return asdict(ReconParams(method=method))


# --------------------------------------------------------------------------------------------
# Planning: everything is checked here, before anything is written or run

#: (option, least value, None allowed): the integer options
_INTEGER_OPTIONS = (("retries", 0, False), ("seed", 0, False), ("sample_seed", 0, False),
                    ("workers", 1, True), ("drjit_threads", 1, True))


def check_options(opts: SweepOptions) -> None:
    """Refuse integer options out of range and a cluster that cannot be had
    (sweep_cluster.check_cluster). Raises InputError."""
    for name, least, optional in _INTEGER_OPTIONS:
        v = getattr(opts, name)
        if v is None and optional:
            continue
        if isinstance(v, bool) or not isinstance(v, int) or v < least:
            raise InputError(None, f"--{name.replace('_', '-')}", f"expected an integer >= "
                                                                  f"{least}, got {v!r}")
    check_cluster(opts.scheduler, opts.workers, opts.drjit_threads)


def _methods(requested) -> list[str]:
    from facedetail.acquisition.methods import METHODS, RUN_METHODS, SPECKLE_RUN_METHODS

    # every point scores the same methods (a sweep over light.stereo_pattern compares them)
    methods = list(requested or RUN_METHODS + SPECKLE_RUN_METHODS)
    for m in methods:
        if m not in METHODS:
            raise InputError(None, "--method", f"expected one of {', '.join(METHODS)}, "
                                               f"got {m!r}")
    if len(set(methods)) != len(methods):
        raise InputError(None, "--method", f"a method is named twice: {methods}")
    return methods


def build_plan(out, vary: list[str], opts: SweepOptions,
               load_heads: Callable[[str], ModuleType]) -> SweepPlan:
    """Check the options, parse the --vary specs into points (the grid, or ``opts.samples``
    seeded samples), validate every point's rig config (load_config through plan_capture, with
    the head module ``load_heads(opts.heads)``) and key its capture and its tasks, one per
    method. Points with one rig config share a capture; a (capture, method) is one task.
    Raises InputError / FaceDetailError; writes nothing."""
    from synthetic_capture.capture import plan_capture

    check_options(opts)
    axes = [sp.parse_vary(s, opts.preset) for s in vary]
    sp.check_axes(axes, opts.samples)
    values = (sp.grid_points(axes) if opts.samples is None else
              sp.sample_points(axes, opts.samples, np.random.default_rng(opts.sample_seed)))
    methods = _methods(opts.methods)
    heads = load_heads(opts.heads)
    points, captures, tasks = [], {}, {}
    for i, v in enumerate(values):
        ov = sp.point_overrides(v, opts.preset)
        try:
            plan, _ = plan_capture(opts.preset, None, opts.seed, ov, heads)
        except InputError as err:
            raise InputError(f"--vary point {i} ({sp.describe(v)})", err.field,
                             err.message) from None
        config = plan.cfg.to_dict()
        ckey = capture_digest(config, opts)
        captures.setdefault(ckey, {"config": config, "overrides": ov, "point": i})
        points.append(Point(i, v, ov, ckey))
        for m in methods:
            tkey = task_digest(ckey, m)
            tasks.setdefault(tkey, Task(tkey, ckey, m))
    return SweepPlan(Path(out).absolute(), opts, axes, points, methods, captures, tasks)


# --------------------------------------------------------------------------------------------
# What is done on disk


def read_record(path: Path) -> dict:
    """A task's result record (results/<tkey>.json), or {"status": "missing", "error"} when it
    is absent or unreadable."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {"status": "missing", "error": "not run"}
    except (json.JSONDecodeError, UnicodeDecodeError):
        return {"status": "missing", "error": f"unreadable result {path.name}"}


def read_records(plan: SweepPlan) -> dict:
    """{tkey: result record} for every task of the plan, in its order."""
    return {k: read_record(plan.result_path(k)) for k in plan.tasks}


def is_done(record: dict) -> bool:
    """Whether a result record can be reused: status "ok" and of this ``RESULT_VERSION``."""
    return record["status"] == "ok" and record.get("version") == RESULT_VERSION


def pending_tasks(plan: SweepPlan) -> dict[str, list[Task]]:
    """The tasks not done yet, by capture: {ckey: [Task, ...]}, both in the plan's order (a
    capture none of whose tasks is pending is left out)."""
    groups: dict[str, list[Task]] = {}
    for t in plan.tasks.values():
        if not is_done(read_record(plan.result_path(t.key))):
            groups.setdefault(t.capture_key, []).append(t)
    return groups


__all__ = ["RESULT_VERSION", "DEFAULT_HEADS", "Evaluator", "SweepOptions", "Point", "Task",
           "SweepPlan", "digest", "capture_digest", "task_digest", "check_options",
           "build_plan", "read_record", "read_records", "is_done", "pending_tasks"]
