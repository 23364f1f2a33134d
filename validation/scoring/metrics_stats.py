"""Summary statistics of a set of per-sample errors, shared by every metric module.

Every summary is a plain dict of Python floats (JSON-ready, never NaN). An empty sample gives
``{"count": 0}`` and omits the other keys: a statistic of nothing is not a number, and a report
must not hold NaN. A regression against a reference that did have samples then fails on the
missing names, which is what should happen when a region or a set of markers disappears.
"""

from __future__ import annotations

import numpy as np

from facedetail.errors import InputError

#: Statistics ``summary_stats`` knows, in the order they are reported.
STAT_KEYS = ("mean", "median", "rms", "p90", "max")


def _stat(values: np.ndarray, key: str) -> float:
    if key == "mean":
        return float(np.mean(values))
    if key == "median":
        return float(np.median(values))
    if key == "rms":
        return float(np.sqrt(np.mean(values * values)))
    if key == "p90":
        return float(np.percentile(values, 90.0))  # linear interpolation between order stats
    if key == "max":
        return float(np.max(values))
    raise ValueError(f"unknown statistic {key!r}; expected one of {STAT_KEYS}")


def as_sample(values, field: str = "values") -> np.ndarray:
    """Flatten ``values`` to a finite (N,) float64 sample or raise InputError naming ``field``."""
    v = np.asarray(values, dtype=np.float64).ravel()
    bad = ~np.isfinite(v)
    if bad.any():
        raise InputError(None, field, f"expected finite numbers, got {int(bad.sum())} "
                                      f"non-finite of {v.size} (select valid samples with the mask)")
    return v


def summary_stats(values, keys: tuple[str, ...] = STAT_KEYS, field: str = "values") -> dict:
    """Summary of a sample: ``{key: float for key in keys}`` plus ``"count"``.

    values : (...) float, finite (flattened). Empty -> ``{"count": 0}`` only.
    """
    v = as_sample(values, field)
    out: dict = {"count": int(v.size)}
    if v.size:
        out.update({k: _stat(v, k) for k in keys})
    return out


def shares_under(values, thresholds: tuple[float, ...], unit: str, field: str = "values") -> dict:
    """Share of the sample strictly below each threshold: ``{"under_<t><unit>": share in [0, 1]}``.

    Empty sample -> ``{}`` (see the module docstring).
    """
    v = as_sample(values, field)
    if not v.size:
        return {}
    return {f"under_{t:g}{unit}": float(np.count_nonzero(v < t) / v.size) for t in thresholds}
