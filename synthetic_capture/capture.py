"""``facedetail capture``: a procedural head through the rig into a dataset on disk.

Output (docs/design.md §4)::

    DIR/capture.json              cameras (OpenCV), the projector, ambient, expressions, markers
    DIR/generic_head.ply          the generic head the method deforms (markers index into it)
    DIR/frames/<expr>/<view>.exr  linear: exposure · radiance, before noise
    DIR/frames/<expr>/<view>.png  the camera's image: noise, sRGB curve, 8 bits
    DIR/truth/...                 see synthetic_capture/truth_format.py
    DIR/COMPLETE                  written last

``capture.json``'s ``expressions`` are the prototypes (neutral first): the method's input. The
held-out expressions (novel ones for scoring synthesis) are rendered too, with their truth, and
listed apart under ``extra.held_out`` (``expressions`` and ``frames``), so a method can read their
images (e.g. to triangulate their markers) without taking them for prototypes.

The scene is built once per head; per expression only vertex positions and normals change.
Every file is written atomically, and a view counts as done only once a marker in ``DIR/.capture``
says so, so ``--resume`` after any crash (kill -9 included) skips finished views and produces the
same bytes as an uninterrupted run: each view's sampler seed and sensor noise derive from
(seed, expression index, view index) alone. A second process on the same DIR is refused by an
OS lock; a non-empty DIR is refused without ``--resume``.
"""

from __future__ import annotations

import importlib
import json
import platform
import re
import shutil
import sys
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

from facedetail.errors import FaceDetailError, InputError
from facedetail.formats.atomic import folder_lock, write_json
from facedetail.formats.capture_format import (
    COMPLETE_FILE,
    FRAME_KINDS,
    STEREO_KIND,
    VIEWS,
    Capture,
    Light,
    MarkerLayout,
    frame_files,
    frame_path,
    is_complete,
    mark_complete,
    write_capture,
)
from facedetail.formats.exr import write_exr
from facedetail.formats.images import write_png
from facedetail.formats.mesh_io import vertex_normals, write_ply
from facedetail.progress import progress

from . import truth_format as tf
from .rig.config import RigConfig, load_config
from .rig.projector import load_pattern, speckle_pattern

STATE_DIR = ".capture"


def stereo_view(view: str) -> str:
    """The name under which a view's stereo (speckle) frame is rendered and marked done."""
    return f"{view}_{STEREO_KIND}"


LOCK_FILE = ".lock"
PATTERN_FILE = "light_pattern.exr"
TEMPLATE_LABELS_FILE = "generic_head_labels.png"
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_\-]*")
HEAD_MODULE = "synthetic_capture.head"  # the procedural head package (head_generator)


@dataclass
class CaptureStats:
    """What one run did, with its timings in seconds (for the benchmark)."""

    out: Path
    views_total: int = 0
    views_rendered: int = 0
    seconds: dict = field(default_factory=dict)

    def add(self, key: str, dt: float) -> None:
        self.seconds[key] = self.seconds.get(key, 0.0) + dt


class _Timer:
    def __init__(self, stats: CaptureStats, key: str):
        self.stats, self.key = stats, key

    def __enter__(self):
        self.t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.stats.add(self.key, time.perf_counter() - self.t0)


def head_generator(name: str = HEAD_MODULE):
    """The head generator module (``make_head`` and ``PRESETS``), with one clear error line if
    it is missing, broken or incomplete (FaceDetailError).

    This package's own (the default) is an ordinary import, made here rather than at the top
    so that a broken head package fails a capture with this one line instead of failing every
    import of this module (captures with another head generator included). Any other module (a
    sweep's ``--heads``, a test stand-in) is imported by its dotted name, the way a sweep's
    workers import it again. A path to a head package (a folder with head.toml, or the file)
    is read and checked instead (synthetic_capture.head_package: InputError before anything
    is written).
    """
    if name != HEAD_MODULE and _is_head_package(name):   # a folder with head.toml
        from .head_package import load_package
        return load_package(name)
    try:
        if name == HEAD_MODULE:
            from . import head as heads
        else:
            heads = importlib.import_module(name)
    except ImportError as exc:
        raise FaceDetailError(f"the head generator ({name}) is not available ({exc})") from None
    if not all(hasattr(heads, a) for a in ("make_head", "PRESETS")):
        raise FaceDetailError(f"the head generator ({name}) is incomplete: it has no make_head "
                              "or PRESETS")
    return heads


def _is_head_package(name: str) -> bool:
    p = Path(name)
    return (p / "head.toml").is_file() or (p.suffix == ".toml" and p.is_file())


def _head_description(head) -> dict:
    """capture.json's ``extra.head`` for a head that describes itself (an imported head: its
    package, placement, generic head); nothing for the procedural head."""
    fn = getattr(head, "description", None)
    return {"head": fn()} if callable(fn) else {}


@dataclass(frozen=True)
class Plan:
    """Everything decided before anything is written: config, head preset, expression order."""

    cfg: RigConfig
    seed: int
    head_preset: object
    head_seed: int
    prototypes: tuple[str, ...]
    held_out: tuple[str, ...]
    controls: dict

    @property
    def order(self) -> tuple[str, ...]:
        return self.prototypes + self.held_out

    @property
    def kinds(self) -> tuple[str, ...]:
        """The frame kinds every view records (capture_format.FRAME_KINDS)."""
        return FRAME_KINDS + ((STEREO_KIND,) if self.cfg.light.stereo_pattern != "none" else ())

    @property
    def views(self) -> tuple[str, ...]:
        """What is rendered per expression: each view, then each view's stereo frame."""
        return VIEWS + tuple(stereo_view(v) for v in VIEWS if STEREO_KIND in self.kinds)

    def fingerprint(self, heads) -> dict:
        out = {"config": self.cfg.to_dict(), "seed": self.seed, "head_seed": self.head_seed,
               "head_module": heads.__name__, "expressions": list(self.order),
               "controls": self.controls}
        if hasattr(heads, "package_fingerprint"):    # a head package: its files' hashes
            out["head_package"] = heads.package_fingerprint()
        return out


def plan_capture(preset: str = "default", config=None, seed: int = 0, overrides=None,
                 heads=None) -> tuple[Plan, object]:
    """Validate the config and the head preset (nothing is written, nothing renders)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(None, "--seed", f"expected an integer >= 0, got {seed!r}")
    cfg = load_config(preset, config, overrides)
    heads = heads or head_generator()
    hp = heads.PRESETS.get(cfg.head.preset)
    if hp is None:
        raise InputError(cfg.source, "head.preset", f"expected one of "
                         f"{', '.join(heads.PRESETS)}, got {cfg.head.preset!r}")
    if cfg.head.identity >= len(hp.identities):
        raise InputError(cfg.source, "head.identity", f"expected an index below "
                         f"{len(hp.identities)} (identities of head preset "
                         f"{cfg.head.preset!r}), got {cfg.head.identity}")
    protos, held = list(hp.expressions), list(hp.held_out)
    if not protos or protos[0] != hp.neutral:
        raise FaceDetailError(f"head preset {cfg.head.preset!r}: the neutral expression "
                              f"{hp.neutral!r} must come first, got {protos[:1]}")
    for name in protos + held:
        if not _NAME.fullmatch(name):
            raise FaceDetailError(f"head preset {cfg.head.preset!r}: expression name {name!r} "
                                  "is not usable as a folder name")
    if set(protos) & set(held) or len(set(protos + held)) != len(protos) + len(held):
        raise FaceDetailError(f"head preset {cfg.head.preset!r}: expression names repeat")
    controls = {e: {k: float(v) for k, v in sorted(c.items())}
                for e, c in list(hp.expressions.items()) + list(hp.held_out.items())}
    # the head's seed: the capture's unless the config fixes it (the same head under other noise)
    base = seed if cfg.head.seed < 0 else cfg.head.seed
    plan = Plan(cfg, seed, hp, base + int(hp.identities[cfg.head.identity]), tuple(protos),
                tuple(held), controls)
    return plan, heads


# --------------------------------------------------------------------------------------------
# The output folder: refusal, lock, resume state


def _visible_entries(out: Path) -> list[Path]:
    return [p for p in out.iterdir() if p.name != LOCK_FILE] if out.is_dir() else []


def _check_out(out: Path, resume: bool) -> None:
    if out.exists() and not out.is_dir():
        raise InputError(str(out), None, "exists and is not a folder")
    entries = _visible_entries(out)
    if entries and not resume:
        raise InputError(str(out), None, "the folder is not empty; pass --resume to finish an "
                                         "interrupted capture, or choose an empty folder")
    if entries and resume and not (out / STATE_DIR / "run.json").is_file() \
            and not is_complete(out):
        raise InputError(str(out), None, "--resume: this folder holds no interrupted capture "
                                         f"({STATE_DIR}/run.json is missing)")


def _clean_temporaries(out: Path) -> None:
    """Remove the temporary files of writes a crash interrupted (hidden, beside their target)."""
    for path in out.rglob(".*"):
        rel = path.relative_to(out).parts
        if path.is_file() and rel[0] not in (LOCK_FILE, STATE_DIR):
            path.unlink()


class _State:
    """Done markers under DIR/.capture: run.json (what this run is), done/<expr>/<view|truth>."""

    def __init__(self, out: Path):
        self.dir = out / STATE_DIR

    def start(self, fingerprint: dict, resume: bool) -> None:
        run = self.dir / "run.json"
        if run.is_file():
            old = json.loads(run.read_text(encoding="utf-8"))
            if old != json.loads(json.dumps(fingerprint)):
                diff = sorted(k for k in fingerprint if old.get(k) != json.loads(
                    json.dumps(fingerprint[k])))
                raise InputError(str(run), ", ".join(diff) or None,
                                 "--resume with a different config, seed or head than the "
                                 "interrupted capture; rerun it as it was, or use another --out")
        else:
            write_json(run, fingerprint)

    def done(self, *parts: str) -> bool:
        return (self.dir / "done" / Path(*parts)).is_file()

    def mark(self, payload: dict, *parts: str) -> None:
        write_json(self.dir / "done" / Path(*parts), payload)

    def read(self, *parts: str) -> dict:
        return json.loads((self.dir / "done" / Path(*parts)).read_text(encoding="utf-8"))

    def remove(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


# --------------------------------------------------------------------------------------------
# The capture


def run_capture(out, *, preset: str = "default", config=None, seed: int = 0,
                resume: bool = False, overrides: dict | None = None, heads=None) -> CaptureStats:
    """Render the dataset into ``out`` (see the module docstring). Returns the run's stats.

    ``config`` : path of a rig TOML file; ``overrides`` : the same layout as a dict, merged last;
    ``heads`` : a module-like object with ``make_head`` and ``PRESETS`` (default: the head
    package). Raises InputError (bad config or folder) before anything is written, LockedError
    if another process writes into ``out``.
    """
    t_start = time.perf_counter()
    plan, heads = plan_capture(preset, config, seed, overrides, heads)
    pattern = load_pattern(plan.cfg.light.pattern) if plan.cfg.light.pattern else None
    if pattern is None and plan.cfg.light.stereo_pattern != "none":
        # the stereo frame swaps the projector's image, so the scene needs one: a uniform
        # image of ones is the uniform light (E has the same law for a pattern value of 1)
        pattern = np.ones((4, 4, 3), np.float32)
    out = Path(out)
    if (out / LOCK_FILE).is_file():
        with folder_lock(out):  # raises LockedError while another process holds it
            pass
    _check_out(out, resume)
    stats = CaptureStats(out, views_total=len(plan.order) * len(plan.views))
    with folder_lock(out):
        _check_out(out, resume)
        if is_complete(out):
            _State(out).remove()
            print(f"facedetail capture: {out} is already complete", file=sys.stderr)
            return stats
        _clean_temporaries(out)
        state = _State(out)
        state.start(plan.fingerprint(heads), resume)
        _Capture(plan, heads, out, state, stats, pattern).run()
    from .rig.mitsuba_env import release_memory
    release_memory()
    stats.seconds["total"] = time.perf_counter() - t_start
    return stats


class _Writer:
    """Writes files in one background thread while the main thread renders (FIFO, so a view's
    done marker still follows its files). At most ``depth`` jobs wait; a job's exception is
    raised in the main thread at the next submit or at drain."""

    def __init__(self, depth: int = 2):
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="capture-writer")
        self._jobs: deque = deque()
        self.depth = depth

    def submit(self, fn, *args) -> None:
        self._jobs.append(self._pool.submit(fn, *args))
        while len(self._jobs) > self.depth or (self._jobs and self._jobs[0].done()):
            self._jobs.popleft().result()

    def drain(self) -> None:
        while self._jobs:
            self._jobs.popleft().result()

    def close(self) -> None:
        self._pool.shutdown(wait=True)


class _Capture:
    def __init__(self, plan: Plan, heads, out: Path, state: _State, stats: CaptureStats,
                 pattern):
        self.plan, self.heads, self.out, self.state, self.stats = plan, heads, out, state, stats
        self.pattern = pattern
        self.cfg = plan.cfg
        self.speckle = speckle_pattern() if STEREO_KIND in plan.kinds else None
        self.cameras = self.cfg.cameras_cv()
        self.softener = None

    def timer(self, key: str) -> _Timer:
        return _Timer(self.stats, key)

    def run(self) -> None:
        plan = self.plan
        with self.timer("head"):
            self.head = self.heads.make_head(plan.head_seed, plan.head_preset.resolution)
        self._write_static()
        pending = {e: [v for v in plan.views if not self.state.done(e, v)] for e in plan.order}
        total = self.stats.views_total
        todo = sum(len(v) for v in pending.values())
        if todo:
            self._build_scene()
        self.bar = progress(None, desc="capture", total=total, unit="view")
        self.bar.update(total - todo)
        self.writer = _Writer()
        # The head's geometry runs in its own thread, one expression ahead of the renderer
        # (one call at a time: the head object need not be thread-safe).
        self._geo_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="capture-geometry")
        work = [(i, e) for i, e in enumerate(plan.order)
                if pending[e] or not self.state.done(e, "truth")]
        ahead = {}
        try:
            for k, (index, expr) in enumerate(work):
                geom = (ahead.pop(k) if k in ahead else self._geometry_async(expr)).result()
                if k + 1 < len(work):
                    ahead[k + 1] = self._geometry_async(work[k + 1][1])
                self._expression(index, expr, pending[expr], geom)
            self.writer.drain()
        finally:
            self._geo_pool.shutdown(wait=True)
            self.writer.close()
            self.bar.close()
        self._finish()

    def _build_scene(self) -> None:
        from .rig.scene import MeshScene, Surface

        head, cfg = self.head, self.cfg
        with self.timer("scene"):
            neutral_n = vertex_normals(head.neutral_vertices, head.faces)
            self.scene = MeshScene(self.cameras, head.faces, head.uv, head.neutral_vertices,
                                   neutral_n, head.albedo(), cfg.light, ambient=cfg.ambient,
                                   surface=Surface(cfg.reflectance), pattern=self.pattern,
                                   spp=cfg.render.spp, sampler=cfg.render.sampler)
            if cfg.reflectance.model == "soft":
                from .rig.soft_normals import NormalSoftener
                self.softener = NormalSoftener(head.neutral_vertices, head.faces,
                                               cfg.reflectance.scatter_mm,
                                               cfg.reflectance.soft_weight)

    # -- files written once ------------------------------------------------------------------

    def _write_static(self) -> None:
        if self.state.done("static"):
            return
        with self.timer("write"):
            generic, _ = self.head.generic_head()
            write_ply(self.out / "generic_head.ply", generic)
            labels = self._template_labels()
            if labels is not None:
                write_png(self.out / TEMPLATE_LABELS_FILE, labels)
            if self.pattern is not None:
                write_exr(self.out / PATTERN_FILE, self.pattern, compression="zip")
        self.state.mark({}, "static")

    def _template_labels(self):
        """The generic head's template region labels (brows, lips, eyes), or None where the
        head package has none (the analytic stand-in)."""
        fn = getattr(self.heads, "template_labels", None)
        return None if fn is None else np.asarray(fn(), np.uint8)

    # -- one expression ----------------------------------------------------------------------

    def _geometry_async(self, expr: str):
        def job():
            with self.timer("geometry"):
                return self.head.geometry(self.plan.controls[expr])
        return self._geo_pool.submit(job)

    def _expression(self, index: int, expr: str, views: list[str], geom) -> None:
        head, plan = self.head, self.plan
        if not self.state.done(expr, "truth"):
            self.writer.submit(self._write_expression_truth, index, expr, geom)
        if not views:
            return
        from .rig.render import render_expression
        from .rig.sensor import render_seed

        with self.timer("normals"):
            normals = geom.normals_detailed          # the head's own: the truth's normals
            shading = self.softener.soften(normals) if self.softener is not None else None
        main = [v for v in views if v in VIEWS]
        seeds = {v: render_seed(plan.seed, index, VIEWS.index(v)) for v in main}
        t0 = time.perf_counter()
        for view, result in render_expression(self.scene, geom.detailed, normals, shading, main,
                                              seeds, head.labels):
            self.stats.add("render", time.perf_counter() - t0)
            self.writer.submit(self._write_view, index, expr, view, result)
            t0 = time.perf_counter()
        stereo = [v for v in VIEWS if stereo_view(v) in views]
        if stereo:
            self._stereo_frames(index, expr, stereo, geom, shading)

    def _stereo_frames(self, index: int, expr: str, views: list[str], geom, shading) -> None:
        """The views' stereo frames: the same expression with the speckle projected (RGB
        only: the truth is the main frames'). Their sampler seeds and sensor noise are their
        own (indices after the main views')."""
        from .rig.sensor import render_seed

        scene = self.scene
        t0 = time.perf_counter()
        scene.set_geometry(geom.detailed, geom.normals_detailed if shading is None else shading)
        scene.set_pattern(self.speckle)
        try:
            for v in views:
                k = len(VIEWS) + VIEWS.index(v)
                radiance, _ = scene.render_rgb(v, render_seed(self.plan.seed, index, k))
                self.stats.add("render", time.perf_counter() - t0)
                self.writer.submit(self._write_stereo_frame, index, expr, v, radiance)
                t0 = time.perf_counter()
        finally:
            scene.set_pattern(self.pattern)

    def _write_stereo_frame(self, index, expr, view, radiance) -> None:
        from .rig.sensor import digitise, view_rng

        with self.timer("sensor"):
            png = digitise(radiance, self.cfg.sensor,
                           view_rng(self.plan.seed, index, len(VIEWS) + VIEWS.index(view)))
        with self.timer("write"):
            write_png(self.out / frame_path(expr, view, STEREO_KIND), png)
        self.state.mark({}, expr, stereo_view(view))
        self.stats.views_rendered += 1
        self.bar.update(1)

    def _write_expression_truth(self, index, expr, geom) -> None:
        head, out = self.head, self.out
        with self.timer("write"):
            if index == 0:  # the texture's truth goes with the neutral (it has the uv_mask)
                tf.write_albedo(out, head.albedo(), head.albedo_layers, head.labels,
                                geom.uv_mask)
            tf.write_uv_maps(out, expr, tf.uv_maps(geom))
            tf.write_meshes(out, expr, head.faces, head.uv, geom.detailed, geom.smooth,
                            geom.normals_detailed, geom.normals_smooth, topology=index == 0)
        markers = np.asarray(geom.detailed, np.float64)[np.asarray(head.marker_vertices)]
        self.state.mark({"markers_mm": markers.tolist()}, expr, "truth")

    def _write_view(self, index, expr, view, result) -> None:
        from .rig.sensor import digitise, exposed, view_rng

        out, sensor = self.out, self.cfg.sensor
        with self.timer("sensor"):
            png = digitise(result.radiance, sensor, view_rng(self.plan.seed, index,
                                                             VIEWS.index(view)))
            linear = exposed(result.radiance, sensor)
        with self.timer("write"):
            write_exr(out / f"frames/{expr}/{view}.exr", linear, compression="zip")
            write_png(out / f"frames/{expr}/{view}.png", png)
            tf.write_view(out, expr, view, result.truth)
        self.state.mark({}, expr, view)
        self.stats.views_rendered += 1
        self.bar.update(1)

    # -- the description files, last ---------------------------------------------------------

    def _finish(self) -> None:
        plan, cfg, head, out = self.plan, self.cfg, self.head, self.out
        with self.timer("write"):
            generic_markers = np.asarray(head.generic_head()[1], np.int64)
            lt = cfg.light
            light = Light("projector", np.asarray(lt.position_mm), lt.direction, lt.fov_deg,
                          lt.intensity)
            markers = MarkerLayout(tuple(head.marker_ids), generic_markers,
                                   np.asarray(head.marker_colour_linear, np.float64),
                                   float(head.marker_diameter_mm))
            extra = {
                "held_out": {"expressions": list(plan.held_out),
                             "frames": frame_files(plan.held_out, plan.kinds)},
                "light_model": "projector: irradiance E = intensity * pattern * cos(theta_s) / "
                               "(d^2 * cos^3(theta_e)), d the distance in mm, theta_s the angle "
                               "of incidence, theta_e the angle off the optical axis",
                "light_up": list(lt.up),
                "light_pattern": PATTERN_FILE if self.pattern is not None else None,
                "generic_head_labels": (TEMPLATE_LABELS_FILE
                                        if (self.out / TEMPLATE_LABELS_FILE).is_file() else None),
                **_head_description(head),
                "ambient_model": "radiance of a uniform environment (shadowed by the head): "
                                 "an unoccluded white Lambertian surface gains this radiance",
                "sensor": {"exr": "linear, exposure * radiance, before noise",
                           "png_curve": cfg.sensor.curve, "png_bits": cfg.sensor.bits,
                           "exposure": cfg.sensor.exposure},
            }
            cap = Capture(out, self.cameras, light, cfg.ambient, list(plan.prototypes),
                          plan.prototypes[0], markers, frame_files(plan.prototypes, plan.kinds),
                          extra=extra)
            write_capture(cap)
            exprs = {}
            for e in plan.order:
                exprs[e] = {"role": "prototype" if e in plan.prototypes else "held_out",
                            "controls": plan.controls[e],
                            "markers_mm": self.state.read(e, "truth")["markers_mm"]}
            doc = {
                "generator": {"rig": cfg.to_dict(), "head_module": self.heads.__name__,
                              "head_preset": cfg.head.preset,
                              "head_resolution": plan.head_preset.resolution,
                              "head_seed": plan.head_seed, "identity": cfg.head.identity,
                              **_head_description(head)},
                "seed": plan.seed,
                "versions": _versions(),
                "neutral": plan.prototypes[0],
                "expression_order": list(plan.order),
                "expressions": exprs,
                "markers": {"ids": list(head.marker_ids),
                            "vertex_indices": np.asarray(head.marker_vertices).tolist(),
                            "generic_vertex_indices": generic_markers.tolist(),
                            "colour_linear": np.asarray(head.marker_colour_linear).tolist(),
                            "diameter_mm": float(head.marker_diameter_mm)},
                "region_codes": dict(getattr(self.heads, "REGION_CODES", {})),
                "views": list(VIEWS),
                "view_layers": list(tf.VIEW_LAYERS),
                "uv_layers": list(tf.UV_LAYERS),
            }
            tf.write_truth_json(out, doc)
            mark_complete(out)
        self.state.remove()


def _versions() -> dict:
    out = {"python": platform.python_version()}
    for dist in ("facedetail", "numpy", "scipy", "mitsuba", "drjit", "colour-science", "OpenEXR",
                 "opencv-contrib-python-headless", "trimesh"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    try:
        import drjit as dr
        out["llvm"] = ".".join(map(str, dr.detail.llvm_version()))
    except Exception:  # the LLVM backend may not be initialised in this process
        out["llvm"] = None
    return out


__all__ = ["run_capture", "plan_capture", "CaptureStats", "COMPLETE_FILE"]
