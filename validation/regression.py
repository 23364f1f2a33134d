"""Regression checks of a report against a reference report, for pytest.

Tolerances are absolute, per metric name or per glob pattern (``fnmatch`` on the dotted name,
e.g. ``"normals.*.angular_error_deg.*"``). ``noise_tolerances`` derives them from two reports of
the same scene rendered at two seeds, so a change must stand out from the renderer's own noise.
"""

from __future__ import annotations

import fnmatch
import math
from typing import Mapping

from facedetail.errors import InputError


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


def compare_reports(report: Mapping, reference: Mapping,
                    tolerances: Mapping[str, float] | None = None, default_rel: float = 1e-6,
                    default_abs: float = 0.0) -> tuple[list[str], list[str]]:
    """(failures, new_names) of ``report`` against ``reference``; see ``assert_report_close``."""
    new = _metrics(report, "report")
    ref = _metrics(reference, "reference")
    tolerances = tolerances or {}
    failures = []
    for name in sorted(ref):
        r = ref[name]
        if name not in new:
            failures.append(f"{name}: missing from the report (reference {r:.6g}); "
                            "metric names only grow")
            continue
        v = new[name]
        tol = tolerance_for(name, tolerances)
        tol = default_abs + default_rel * abs(r) if tol is None else tol
        diff = abs(v - r)
        if not (diff <= tol) or not math.isfinite(v):
            failures.append(f"{name}: {v:.6g} vs reference {r:.6g} (|diff| {diff:.3g} > tol {tol:.3g})")
    return failures, sorted(set(new) - set(ref))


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
