"""The machine-readable report: a flat map of dotted metric names to numbers, plus metadata.

``report.json`` (schema_version 1)::

    {
      "schema_version": 1,
      "metrics": {"normals.skin.angular_error_deg.median": 2.31, ...},   # finite numbers only
      "metadata": {"dataset_hash": ..., "seed": ..., "versions": {...}, "git_revision": ...}
    }

Metric names only grow: a new metric is a new name; renaming or removing a name, or changing
what it measures, is a schema change and bumps ``SCHEMA_VERSION``. The file is written with
sorted keys and fixed indentation, so identical metrics and metadata give identical bytes; the
metadata holds a timestamp only when asked to (``report_metadata(timestamp=True)``).
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import json
import math
import numbers
import os
import platform
import subprocess
from pathlib import Path

from facedetail.errors import InputError
from facedetail.formats.atomic import write_json

#: Version of the report layout above. 1: {schema_version, metrics, metadata}.
SCHEMA_VERSION = 1

#: Distributions whose versions every report records ("not installed" where absent).
VERSIONED_PACKAGES = ("facedetail", "numpy", "scipy", "scikit-image", "colour-science",
                      "trimesh", "opencv-contrib-python-headless", "OpenEXR", "mitsuba", "drjit")


def _number(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(None, name, f"expected a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(None, name, f"expected a finite number, got {v} "
                                     "(a report cannot hold NaN or infinity)")
    return v


def flatten(nested: dict, prefix: str = "") -> dict[str, float]:
    """Nested dict of numbers -> flat {dotted name: float}, sorted by name.

    ``{"normals": {"skin": {"angular_error_deg": {"median": 2.3}}}}`` ->
    ``{"normals.skin.angular_error_deg.median": 2.3}``. Keys may already hold dots
    (``{"normals.skin": stats}``) as long as no two paths give the same name. Values must be
    finite real numbers (numpy scalars included, bool and None excluded): InputError otherwise,
    naming the dotted path.
    """
    flat: dict[str, float] = {}
    _flatten_into(nested, prefix, flat)
    return dict(sorted(flat.items()))


def _flatten_into(node, prefix: str, flat: dict[str, float]) -> None:
    if not isinstance(node, dict):
        raise InputError(None, prefix or "metrics", f"expected a dict, got {type(node).__name__}")
    for key, value in node.items():
        if not isinstance(key, str) or not key or any(not s for s in key.split(".")):
            raise InputError(None, prefix or "metrics", f"bad metric name part {key!r} "
                                                        "(expected non-empty dotted names)")
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            _flatten_into(value, name, flat)
            continue
        if name in flat:
            raise InputError(None, name, "the same metric name is produced twice")
        flat[name] = _number(value, name)


def package_versions(packages: tuple[str, ...] = VERSIONED_PACKAGES) -> dict[str, str]:
    """{distribution: version} for ``packages`` plus "python"; "not installed" where absent.

    Read from installed metadata, so nothing (mitsuba included) is imported.
    """
    out = {"python": platform.python_version()}
    for name in packages:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def git_revision(folder: str | os.PathLike | None = None) -> str:
    """Commit of the checkout holding ``folder`` (default: this package), "+dirty" if tracked files
    changed, or "unknown" without git or outside a repository. Read-only git commands only."""
    folder = Path(folder) if folder is not None else Path(__file__).resolve().parent
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}  # never write the index

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(folder), *args], capture_output=True, text=True,
                              check=True, timeout=10, env=env).stdout.strip()

    try:
        rev = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "") if rev else "unknown"


def report_metadata(*, dataset_hash: str | None = None, seed: int | None = None,
                    extra: dict | None = None, timestamp: bool | str = False) -> dict:
    """Metadata for ``write_report_json``: dataset hash, seed, package versions, git revision.

    ``extra`` is merged in (e.g. the method names, the reconstruction's path). ``timestamp``:
    False (default, reproducible bytes), True (now, UTC ISO 8601) or a given string.
    """
    meta = {"dataset_hash": dataset_hash, "seed": seed, "versions": package_versions(),
            "git_revision": git_revision()}
    if timestamp is True:
        meta["timestamp"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    elif isinstance(timestamp, str):
        meta["timestamp"] = timestamp
    meta.update(extra or {})
    return meta


def write_report_json(path: str | os.PathLike, metrics: dict[str, float], metadata: dict) -> None:
    """Write ``report.json`` atomically (layout in the module docstring).

    metrics : the flat map (``flatten``'s output; checked again here, a nested dict is flattened);
    metadata : JSON-able dict
    (``report_metadata()``). Same inputs, same bytes.
    """
    try:
        flat = flatten(metrics)  # a flat map comes back unchanged, sorted; checks every value
    except InputError as err:
        raise InputError(str(path), f"metrics.{err.field}", err.message) from None
    if not isinstance(metadata, dict):
        raise InputError(str(path), "metadata", f"expected a dict, got {type(metadata).__name__}")
    try:
        json.dumps(metadata, allow_nan=False)
    except (TypeError, ValueError) as err:
        raise InputError(str(path), "metadata", f"not JSON-serialisable: {err}") from None
    write_json(path, {"schema_version": SCHEMA_VERSION, "metrics": flat,
                      "metadata": metadata})


def read_report_json(path: str | os.PathLike) -> dict:
    """Read a report: {"schema_version": int, "metrics": {name: float}, "metadata": dict}.

    InputError for a missing file, bad JSON, a newer schema than this code knows, or metrics
    that are not a flat map of finite numbers.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), None, "file not found (expected a report.json)")
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(str(path), None, f"not valid JSON: {err}") from None
    if not isinstance(obj, dict):
        raise InputError(str(path), None, "expected a JSON object")
    version = obj.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise InputError(str(path), "schema_version", f"expected a positive integer, got {version!r}")
    if version > SCHEMA_VERSION:
        raise InputError(str(path), "schema_version", f"written by a newer version ({version}); "
                                                      f"this code reads up to {SCHEMA_VERSION}")
    metrics = obj.get("metrics")
    if not isinstance(metrics, dict):
        raise InputError(str(path), "metrics", "expected an object of dotted names to numbers")
    for name, value in metrics.items():
        if isinstance(value, dict):
            raise InputError(str(path), f"metrics.{name}", "expected a number (metrics are flat)")
        try:
            _number(value, name)
        except InputError as err:
            raise InputError(str(path), f"metrics.{name}", err.message) from None
    metadata = obj.get("metadata", {})
    if not isinstance(metadata, dict):
        raise InputError(str(path), "metadata", "expected an object")
    return {"schema_version": version, "metrics": {k: float(v) for k, v in metrics.items()},
            "metadata": metadata}
