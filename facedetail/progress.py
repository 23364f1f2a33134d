"""Progress bars for long steps (tqdm on stderr; quiet when FACEDETAIL_QUIET=1)."""

from __future__ import annotations

import os

from tqdm.auto import tqdm


def progress(iterable=None, *, desc: str, total: int | None = None, unit: str = "it",
             disable: bool = False):
    """Wrap ``iterable`` in a progress bar on stderr (none if ``disable``)."""
    return tqdm(iterable, desc=desc, total=total, unit=unit, dynamic_ncols=True, leave=False,
                disable=disable or os.environ.get("FACEDETAIL_QUIET") == "1")
