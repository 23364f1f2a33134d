"""Regression checks of a report against a reference report, for pytest.

Tolerances are absolute, per metric name or per glob pattern (``fnmatch`` on the dotted name,
e.g. ``"normals.*.angular_error_deg.*"``). ``noise_tolerances`` derives them from two reports of
the same scene rendered at two seeds, so a change must stand out from the renderer's own noise.

``compare_metrics`` is the structured comparison behind ``compare_reports`` and ``facedetail
compare`` (validation/compare_cli.py): which metrics moved beyond their tolerance, and whether each
move is better or worse (``direction``). ``read_report``, ``read_tolerances`` and
``write_tolerances`` are the files that command reads and writes.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import json
import math
import numbers
import os
from pathlib import Path
from typing import Mapping

from facedetail.errors import InputError
from facedetail.formats.atomic import write_text

#: Which way is better, per glob pattern on the dotted metric name; the first pattern that matches
#: decides (``*under_*`` before ``*angular_error*``: a share of pixels under a threshold error is
#: better higher). The one table: the HTML reports bold the best value by it too.
BETTER_DIRECTIONS = {"*psnr*": "higher", "*ssim*": "higher", "*under_*": "higher",
                     "*angular_error*": "lower", "*_mm*": "lower", "*ciede*": "lower",
                     "*nmse*": "lower", "*detail_captured*": "higher", "*coverage*": "higher",
                     "*px*": "lower"}

#: report.json layouts this module reads (validation.report.report_json.SCHEMA_VERSION).
_REPORT_SCHEMA = 1


def _metrics(report: Mapping, field: str) -> dict[str, float]:
    """The flat metric map of a report dict ({"metrics": ...}) or of a flat map itself."""
    m = report.get("metrics", report) if isinstance(report, Mapping) else None
    if not isinstance(m, Mapping) or any(isinstance(v, Mapping) for v in m.values()):
        raise InputError(None, field, "expected a report ({'metrics': flat map}) or a flat map "
                                      "of dotted names to numbers")
    return {str(k): float(v) for k, v in m.items()}


def tolerance_for(name: str, tolerances: Mapping[str, float]) -> float | None:
    """The absolute tolerance of ``name``: an exact key first, else the first glob pattern (in the
    mapping's order) that matches; None when nothing matches."""
    if name in tolerances:
        return float(tolerances[name])
    for pattern, tol in tolerances.items():
        if fnmatch.fnmatchcase(name, pattern):
            return float(tol)
    return None


def direction(name: str, better: Mapping[str, str] = BETTER_DIRECTIONS) -> str | None:
    """"lower" or "higher": which way ``name`` is better (the first glob pattern of ``better``
    that matches, as in the HTML report); None when no pattern matches."""
    for pattern, way in better.items():
        if fnmatch.fnmatchcase(name, pattern):
            return way
    return None


@dataclasses.dataclass(frozen=True)
class Move:
    """A metric whose value moved beyond its tolerance (or is not finite).

    verdict : "better" or "worse" (``direction`` knows the metric), "changed" (it does not), or
    "not finite" (the value or the reference is NaN or infinite; never within a tolerance).
    """

    name: str
    reference: float
    value: float
    tolerance: float
    verdict: str

    @property
    def fails(self) -> bool:
        """Everything but an improvement is a regression."""
        return self.verdict != "better"


@dataclasses.dataclass
class Comparison:
    """``compare_metrics``'s result. ``failed``: a move that is not an improvement, or a metric
    missing from the report (names only grow); new metrics and improvements never fail."""

    compared: int                     # reference metrics present in the report
    moves: list[Move] = dataclasses.field(default_factory=list)            # by name
    missing: dict[str, float] = dataclasses.field(default_factory=dict)    # name: reference value
    new: list[str] = dataclasses.field(default_factory=list)               # only in the report

    @property
    def regressions(self) -> list[Move]:
        return [m for m in self.moves if m.fails]

    @property
    def improvements(self) -> list[Move]:
        return [m for m in self.moves if not m.fails]

    @property
    def failed(self) -> bool:
        return bool(self.regressions or self.missing)


def compare_metrics(report: Mapping, reference: Mapping,
                    tolerances: Mapping[str, float] | None = None, default_rel: float = 1e-6,
                    default_abs: float = 0.0, better: Mapping[str, str] = BETTER_DIRECTIONS
                    ) -> Comparison:
    """Every metric of ``reference`` against ``report`` (the rule of ``assert_report_close``):
    a metric moved when |value - reference| exceeds its tolerance (``tolerance_for``, else
    default_abs + default_rel * |reference|), and is judged with ``direction``."""
    new = _metrics(report, "report")
    ref = _metrics(reference, "reference")
    tolerances = tolerances or {}
    out = Comparison(compared=0, new=sorted(set(new) - set(ref)))
    for name in sorted(ref):
        r = ref[name]
        if name not in new:
            out.missing[name] = r
            continue
        out.compared += 1
        v = new[name]
        tol = tolerance_for(name, tolerances)
        tol = default_abs + default_rel * abs(r) if tol is None else tol
        if not (math.isfinite(v) and math.isfinite(r)):
            out.moves.append(Move(name, r, v, tol, "not finite"))
        elif not abs(v - r) <= tol:
            way = direction(name, better)
            verdict = ("changed" if way is None
                       else "better" if (v < r) == (way == "lower") else "worse")
            out.moves.append(Move(name, r, v, tol, verdict))
    return out


def compare_reports(report: Mapping, reference: Mapping,
                    tolerances: Mapping[str, float] | None = None, default_rel: float = 1e-6,
                    default_abs: float = 0.0) -> tuple[list[str], list[str]]:
    """(failures, new_names) of ``report`` against ``reference``; see ``assert_report_close``.
    Any move beyond tolerance fails here, improvements included (``compare_metrics`` tells them
    apart)."""
    c = compare_metrics(report, reference, tolerances, default_rel, default_abs)
    lines = {name: f"{name}: missing from the report (reference {r:.6g}); metric names only grow"
             for name, r in c.missing.items()}
    for m in c.moves:
        lines[m.name] = (f"{m.name}: {m.value:.6g} vs reference {m.reference:.6g} "
                         f"(|diff| {abs(m.value - m.reference):.3g} > tol {m.tolerance:.3g})")
    return [lines[n] for n in sorted(lines)], c.new


def assert_report_close(report: Mapping, reference: Mapping,
                        tolerances: Mapping[str, float] | None = None, default_rel: float = 1e-6,
                        default_abs: float = 0.0) -> list[str]:
    """Assert every reference metric is in ``report`` and within its tolerance.

    report, reference : report dicts ({"metrics": flat map, ...}) or flat maps.
    tolerances : {exact name or glob pattern: absolute tolerance} (``tolerance_for``); a metric
    no entry matches must satisfy |value - ref| <= default_abs + default_rel * |ref|.
    A name missing from ``report`` fails; names only in ``report`` are allowed (names only grow)
    and returned. Raises AssertionError listing every failing metric.
    """
    failures, new_names = compare_reports(report, reference, tolerances, default_rel, default_abs)
    if failures:
        raise AssertionError(f"{len(failures)} metric(s) differ from the reference:\n  "
                             + "\n  ".join(failures))
    return new_names


def noise_tolerances(report_seed_a: Mapping, report_seed_b: Mapping, *more_reports: Mapping,
                     factor: float = 3.0, floor: float | Mapping[str, float] = 1e-9,
                     rel_floor: float = 0.0) -> dict[str, float]:
    """Per-metric absolute tolerances from reports of one scene rendered at different seeds.

    spread = max - min of a metric over the reports (|a - b| for two), and
    tol = max(factor * spread, floor, rel_floor * max |value|) for every name in all reports.
    floor : one absolute floor, or {exact name or glob pattern: floor} (``tolerance_for``;
    unmatched names get 0), e.g. ``{"*.under_*": 0.01}`` for shares that sit at 1.0 at both seeds.

    Two seeds give one sample of the seed-to-seed spread, and the ratio of two such samples has
    heavy (Cauchy-like) tails: with factor 3, an independent third seed exceeds the tolerance of a
    given metric about one time in five. Pass more reports (the range grows with their number)
    and set floors; better still, compare reports rendered at the same seed (the renderer is
    deterministic) and keep these tolerances for changes that move the noise.
    Names missing from any report get no entry (they fall back to the default tolerance).
    """
    reports = [_metrics(r, f"report {i}")
               for i, r in enumerate((report_seed_a, report_seed_b, *more_reports))]
    if not (factor > 0 and rel_floor >= 0):
        raise InputError(None, "factor", "expected factor > 0 and rel_floor >= 0")
    floors = floor if isinstance(floor, Mapping) else {"*": floor}
    if any(float(f) < 0 for f in floors.values()):
        raise InputError(None, "floor", "expected floors >= 0")
    names = sorted(set.intersection(*(set(r) for r in reports)))
    out = {}
    for name in names:
        values = [r[name] for r in reports]
        spread = max(values) - min(values)
        out[name] = max(factor * spread, tolerance_for(name, floors) or 0.0,
                        rel_floor * max(abs(v) for v in values))
    return out


def read_report(path: str | os.PathLike) -> dict[str, float]:
    """The flat metric map of a report.json (validation/report/report_json.py), for comparison.

    Like ``read_report_json``, except that NaN and infinity (which JSON readers accept) are kept,
    for ``compare_metrics`` to flag as regressions rather than refusing the file. InputError
    naming the file (and the field) for a missing file, bad JSON, or a JSON that is not a report.
    """
    path = Path(path)
    what = ("expected a report.json: {\"schema_version\": 1, \"metrics\": {dotted name: number}, "
            "...}, as facedetail run and score write")
    obj = _read_json(path, "file not found (" + what + ")")
    if not isinstance(obj, dict) or not isinstance(obj.get("metrics"), dict):
        got = (f"a JSON {type(obj).__name__}" if not isinstance(obj, dict)
               else "no \"metrics\" field" if "metrics" not in obj
               else f"\"metrics\" is a {type(obj['metrics']).__name__}")
        raise InputError(str(path), None, f"not a report ({what}); got {got}")
    version = obj.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise InputError(str(path), "schema_version",
                         f"expected a positive integer, got {version!r}")
    if version > _REPORT_SCHEMA:
        raise InputError(str(path), "schema_version", f"written by a newer version ({version}); "
                                                      f"this code reads up to {_REPORT_SCHEMA}")
    out = {}
    for name, value in obj["metrics"].items():
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise InputError(str(path), f"metrics.{name}",
                             f"expected a number (metrics are a flat map), got "
                             f"{type(value).__name__} {_short(value)}")
        out[name] = float(value)
    return out


def read_tolerances(path: str | os.PathLike) -> dict[str, float]:
    """A tolerance file: a JSON object {exact metric name or glob pattern: absolute tolerance >=
    0}, in the file's order (the order in which patterns are tried; ``tolerance_for``)."""
    path = Path(path)
    obj = _read_json(path, "file not found (expected a tolerance file: a JSON object of metric "
                           "names or glob patterns to absolute tolerances)")
    if not isinstance(obj, dict):
        raise InputError(str(path), None, "expected a JSON object of metric names or glob "
                                          "patterns to absolute tolerances, got a JSON "
                                          f"{type(obj).__name__}")
    out = {}
    for name, value in obj.items():
        out[name] = _tolerance_value(value, str(path), name)
    return out


def write_tolerances(path: str | os.PathLike, tolerances: Mapping[str, float]) -> None:
    """Write ``tolerances`` (``noise_tolerances``'s output, or any {name or glob pattern:
    absolute tolerance}) as the JSON object ``read_tolerances`` reads, atomically; the order is
    kept, since patterns are tried in it."""
    checked = {str(k): _tolerance_value(v, str(path), str(k)) for k, v in tolerances.items()}
    write_text(path, json.dumps(checked, indent=2, allow_nan=False) + "\n")


def _tolerance_value(value, file: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(file, name, "expected an absolute tolerance (a number >= 0), got "
                                     f"{type(value).__name__} {_short(value)}")
    v = float(value)
    if not (math.isfinite(v) and v >= 0):
        raise InputError(file, name, f"expected an absolute tolerance (a finite number >= 0), "
                                     f"got {v!r}")
    return v


def _read_json(path: Path, not_found: str):
    if not path.is_file():
        raise InputError(str(path), None, not_found)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(str(path), None, f"not valid JSON ({err})") from None
    except OSError as err:
        raise InputError(str(path), None, f"cannot read the file ({err.strerror})") from None


def _short(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."
