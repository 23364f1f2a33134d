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


def noise_tolerances(report_seed_a: Mapping, report_seed_b: Mapping, factor: float = 3.0,
                     floor: float = 1e-9, rel_floor: float = 0.0) -> dict[str, float]:
    """Per-metric absolute tolerances from two reports of one scene rendered at two seeds.

    tol = max(factor * |a - b|, floor, rel_floor * max(|a|, |b|)) for every name in both.
    |a - b| is one sample of the seed-to-seed spread (its mean is 2/√π ≈ 1.13 σ for Gaussian
    noise of σ per report), so ``factor`` should be generous and ``floor``/``rel_floor`` keep a
    metric that happened to agree by chance from getting a zero tolerance.
    Names in only one report get no entry (they fall back to the default tolerance).
    """
    a = _metrics(report_seed_a, "report_seed_a")
    b = _metrics(report_seed_b, "report_seed_b")
    if not (factor > 0 and floor >= 0 and rel_floor >= 0):
        raise InputError(None, "factor", "expected factor > 0, floor >= 0, rel_floor >= 0")
    return {name: max(factor * abs(a[name] - b[name]), floor,
                      rel_floor * max(abs(a[name]), abs(b[name])))
            for name in sorted(set(a) & set(b))}
