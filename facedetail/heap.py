"""Returning freed memory to the system between long steps."""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import gc


@functools.cache
def _libc():
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return None


def release_freed_memory() -> None:
    """Free unreachable reference cycles (``gc.collect``), then hand the heap's free pages back
    to the system (glibc's ``malloc_trim``; elsewhere nothing). Worth it between the steps of a
    long job: numpy-heavy code allocates few Python objects, so the cyclic collector seldom runs
    and a cycle holding large arrays can outlive its step; and freed blocks scattered through
    the heap (threads make it worse) otherwise stay resident and add to every later peak."""
    gc.collect()
    libc = _libc()
    trim = getattr(libc, "malloc_trim", None) if libc is not None else None
    if trim is not None:
        trim(0)
