"""User-facing errors: one clear message, a non-zero exit, no traceback."""

from __future__ import annotations


class FaceDetailError(Exception):
    """Base class of every error caused by the user's input or environment.

    The command line prints ``str(err)`` and exits with ``exit_code``.
    """

    exit_code = 2


class InputError(FaceDetailError):
    """A bad input: names the file, the field (a JSON path) and what was expected.

    >>> str(InputError("capture.json", "cameras.left.K", "expected 3x3 numbers, got 3x2"))
    'capture.json: cameras.left.K: expected 3x3 numbers, got 3x2'
    """

    def __init__(self, file: str | None, field: str | None, message: str):
        self.file, self.field, self.message = file, field, message
        parts = [p for p in (file, field, message) if p]
        super().__init__(": ".join(str(p) for p in parts))


class NotImplementedStage(FaceDetailError):
    """A subcommand or stage that a later issue has not filled in yet."""

    exit_code = 3


class LockedError(FaceDetailError):
    """Another process is writing into the same output folder."""

    exit_code = 4
