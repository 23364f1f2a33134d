"""Like-for-like comparison of methods: one set of pixels for all, coverage beside it, and the
share of the achievable gain a method captured.

Every metric that compares methods (and the ``none`` and oracle references) is computed on the
pixels or texels that *all* of them cover (``common_valid``), so that a method cannot win by
abstaining where the others are wrong; what each method covers on its own is a separate
metric (``coverage``).
"""

from __future__ import annotations

from typing import Iterable, Mapping

import numpy as np

from facedetail.errors import InputError

NONE = "none"                      # no detail at all: the reference every method must beat
ORACLE = "oracle_normals"          # the method's front end with the true normals substituted


def none_on(stage: str) -> str:
    """The no-detail column on a coarse stage's head other than the first method's, which
    ``none`` holds (``none_stereo``: the whole-result relighting's, validation/run.py)."""
    return f"{NONE}_{stage}"


def common_valid(masks: Iterable[np.ndarray], within: np.ndarray) -> np.ndarray:
    """(H, W) bool: the pixels of ``within`` that every mask (each (H, W) bool) covers."""
    out = np.asarray(within, bool).copy()
    for k, m in enumerate(masks):
        if np.shape(m) != out.shape:
            raise InputError(None, "mask", f"methods compared on one set of pixels need one "
                                           f"shape: mask {k} is {np.shape(m)}, expected {out.shape}")
        out &= m
    return out


def coverage(valid: np.ndarray, domain: np.ndarray) -> tuple[int, int]:
    """(pixels of ``domain`` that ``valid`` covers, pixels of ``domain``): pooled over
    expressions by summing both, then divided (``share``)."""
    d = np.asarray(domain, bool)
    return int((np.asarray(valid, bool) & d).sum()), int(d.sum())


def share(counts: Iterable[tuple[int, int]]) -> float:
    """Sum of covered / sum of domain over ``counts`` (0 when the domain is empty)."""
    got = total = 0
    for a, b in counts:
        got, total = got + a, total + b
    return got / total if total else 0.0


def detail_captured(e_none: float | None, e_method: float | None,
                    e_oracle: float | None) -> float | None:
    """(E_none − E_method) / (E_none − E_oracle) for an error E (lower is better): 1 when the
    method reaches the oracle, 0 when it is no better than no detail, negative when its detail
    hurts. None when a figure is missing or the oracle is no better than ``none`` (nothing is
    achievable, so no share can be given)."""
    if e_none is None or e_method is None or e_oracle is None:
        return None
    gain = e_none - e_oracle
    if not gain > 0:
        return None
    return float((e_none - e_method) / gain)


def captured_by_method(errors: Mapping[str, float | None], methods: Iterable[str],
                       oracle: str = ORACLE, none: str = NONE) -> dict[str, float]:
    """{method: detail_captured} of the methods with a defined share (see detail_captured)."""
    out = {}
    for m in methods:
        v = detail_captured(errors.get(none), errors.get(m), errors.get(oracle))
        if v is not None:
            out[m] = v
    return out
