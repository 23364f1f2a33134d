"""Progress bars for long steps (tqdm on stderr; quiet when FACEDETAIL_QUIET=1).

On a terminal a finished bar is cleared; on anything else (a log file, a pipe) its last state is
kept and ends with a newline, so that what follows starts on its own line. ``close_bars`` closes
the bars still live, for an error message printed while one is drawn (facedetail/cli.py).
"""

from __future__ import annotations

import os
import sys

from tqdm.auto import tqdm


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):   # no isatty, or a closed stream
        return False


def progress(iterable=None, *, desc: str, total: int | None = None, unit: str = "it",
             disable: bool = False):
    """Wrap ``iterable`` in a progress bar on stderr (none if ``disable``)."""
    return tqdm(iterable, desc=desc, total=total, unit=unit, dynamic_ncols=True,
                leave=not _isatty(sys.stderr),
                disable=disable or os.environ.get("FACEDETAIL_QUIET") == "1")


def close_bars() -> None:
    """Close every live progress bar, innermost first: cleared from a terminal, and ended with a
    newline elsewhere, so that the next line written to stderr starts at the line's beginning."""
    for bar in sorted(list(tqdm._instances), key=lambda b: -abs(getattr(b, "pos", 0))):
        try:
            bar.close()
        except Exception:   # a bar on a closed stream: nothing left to tidy
            pass
